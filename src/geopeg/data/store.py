"""The dataset store, by its older name: every public name of the modules it was split into.

New code imports from the modules themselves: :mod:`geopeg.data.layout` (what a file holds),
:mod:`geopeg.data.locking` (opening, HDF5's file lock), :mod:`geopeg.data.reader`,
:mod:`geopeg.data.repair` and :mod:`geopeg.data.writer`; this module keeps
``from geopeg.data.store import ...`` working for existing callers.
"""

from geopeg.data.layout import (
    ACTION_AHEAD,
    DEMO_RE,
    ENV_NAME,
    ENV_VERSION,
    MASK_DTYPE,
    SETTINGS_ATTR,
    Demo,
    actions_from_proprio,
    delta_actions,
    demo_index,
    is_valid_index,
    make_env_args,
)
from geopeg.data.locking import (
    is_lock_error,
    open_dataset,
    open_locked,
)
from geopeg.data.reader import (
    demo_seeds,
    failed_seeds,
    is_complete,
    list_demos,
    load_env_args,
    load_env_config,
    masked_demos,
    read_demo,
    read_env_args,
    read_settings,
    scan,
)
from geopeg.data.repair import (
    append_mask,
    repair,
    write_masks,
)
from geopeg.data.writer import (
    DemoWriter,
    canonical,
    init_file,
    write_demo,
)

__all__ = [
    "ACTION_AHEAD",
    "DEMO_RE",
    "ENV_NAME",
    "ENV_VERSION",
    "MASK_DTYPE",
    "SETTINGS_ATTR",
    "Demo",
    "actions_from_proprio",
    "delta_actions",
    "demo_index",
    "is_valid_index",
    "make_env_args",
    "is_lock_error",
    "open_dataset",
    "open_locked",
    "demo_seeds",
    "failed_seeds",
    "is_complete",
    "list_demos",
    "load_env_args",
    "load_env_config",
    "masked_demos",
    "read_demo",
    "read_env_args",
    "read_settings",
    "scan",
    "append_mask",
    "repair",
    "write_masks",
    "DemoWriter",
    "canonical",
    "init_file",
    "write_demo",
]
