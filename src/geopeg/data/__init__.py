"""geopeg.data: demonstration datasets in robomimic's HDF5 layout.

Reading API (training and evaluation use these): :func:`list_demos`, :func:`read_demo`,
:func:`load_env_args`, :func:`load_env_config`, :func:`open_dataset`, :func:`delta_actions`.
Collection: :class:`CollectConfig` and :func:`collect_dataset` (``geopeg collect``), both in
the module ``geopeg.data.collect``. Repairing an open file after an interruption:
:func:`repair_file` (module ``geopeg.data.repair``); by path, :func:`repair_dataset`.

Modules, along the data path: ``layout`` (what a file holds), ``locking`` (opening it),
``reader``, ``repair``, ``writer``, ``resume`` (what ``--resume`` may continue), ``merge``
(shards into one file), ``seeds`` (which seeds a job attempts), ``collect``, ``inspection``.
``store`` re-exports the public names of layout/locking/reader/repair/writer.
"""

from geopeg.data.collect import CollectConfig, collect_dataset
from geopeg.data.inspection import dataset_info, repair_dataset, verify_dataset, write_video
from geopeg.data.layout import ENV_NAME, ENV_VERSION, Demo, actions_from_proprio, delta_actions
from geopeg.data.locking import open_dataset
from geopeg.data.reader import list_demos, load_env_args, load_env_config, read_demo
from geopeg.data.repair import repair_file
from geopeg.data.writer import DemoWriter

__all__ = [
    "ENV_NAME",
    "ENV_VERSION",
    "CollectConfig",
    "Demo",
    "DemoWriter",
    "actions_from_proprio",
    "collect_dataset",
    "delta_actions",
    "list_demos",
    "load_env_args",
    "load_env_config",
    "open_dataset",
    "read_demo",
    "repair_file",
    "repair_dataset",
    "dataset_info",
    "verify_dataset",
    "write_video",
]
