"""geopeg.data: demonstration datasets in robomimic's HDF5 layout.

Reading API (training and evaluation use these): :func:`list_demos`, :func:`read_demo`,
:func:`load_env_args`, :func:`load_env_config`, :func:`open_dataset`, :func:`delta_actions`.
Collection: :class:`CollectConfig` and ``collect(cfg)`` (``geopeg collect``). The package
attribute ``collect`` is the submodule ``geopeg.data.collect``, made callable so that
``geopeg.data.collect(cfg)`` and ``geopeg.data.collect.collect(cfg)`` are the same call.

Modules, along the data path: ``layout`` (what a file holds), ``locking`` (opening it),
``reader``, ``repair``, ``writer``, ``merge`` (shards into one file), ``seeds`` and ``resume``
(which seeds a job attempts, what ``--resume`` may continue), ``collect``, ``inspection``.
``store`` re-exports the public names of layout/locking/reader/repair/writer.
"""

from geopeg.data import collect
from geopeg.data.collect import CollectConfig, collect_dataset
from geopeg.data.inspection import dataset_info, repair_dataset, verify_dataset, write_video
from geopeg.data.layout import ENV_NAME, ENV_VERSION, Demo, actions_from_proprio, delta_actions
from geopeg.data.locking import open_dataset
from geopeg.data.reader import list_demos, load_env_args, load_env_config, read_demo
from geopeg.data.repair import repair
from geopeg.data.writer import DemoWriter

__all__ = [
    "ENV_NAME",
    "ENV_VERSION",
    "CollectConfig",
    "Demo",
    "DemoWriter",
    "actions_from_proprio",
    "collect",
    "collect_dataset",
    "delta_actions",
    "list_demos",
    "load_env_args",
    "load_env_config",
    "open_dataset",
    "read_demo",
    "repair",
    "repair_dataset",
    "dataset_info",
    "verify_dataset",
    "write_video",
]
