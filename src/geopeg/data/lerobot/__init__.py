"""LeRobot v3.0 interop: export geopeg HDF5 datasets as LeRobot dataset folders, import back.

``export_lerobot(src_hdf5, out_dir, video_codec="av1")`` writes LeRobot's v3.0 layout with
pyarrow and PyAV (no dependency on ``lerobot``); ``import_lerobot(dir, out_hdf5)`` reads one
back (``geopeg data export`` / ``geopeg data import``). The schema and the constants it
follows are in :mod:`geopeg.data.lerobot.schema`.
"""

from geopeg.data.lerobot.export import export_lerobot
from geopeg.data.lerobot.import_ import import_lerobot, read_info
from geopeg.data.lerobot.schema import CODEBASE_VERSION, FPS, task_string
from geopeg.data.lerobot.video import CODECS, DEFAULT_CODEC

__all__ = [
    "CODEBASE_VERSION",
    "CODECS",
    "DEFAULT_CODEC",
    "FPS",
    "export_lerobot",
    "import_lerobot",
    "read_info",
    "task_string",
]
