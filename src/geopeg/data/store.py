"""The dataset store, by its older name: every public name of the modules it was split into.

New code imports from the modules themselves: :mod:`geopeg.data.layout` (what a file holds),
:mod:`geopeg.data.locking` (opening, HDF5's file lock), :mod:`geopeg.data.reader`,
:mod:`geopeg.data.repair` and :mod:`geopeg.data.writer`; this module keeps
``from geopeg.data.store import ...`` working for existing callers. Its names are each
module's own ``__all__``, so a name added there is re-exported here without a second list.
"""

from geopeg.data import layout, locking, reader, repair, writer
from geopeg.data.layout import *  # noqa: F403
from geopeg.data.locking import *  # noqa: F403
from geopeg.data.reader import *  # noqa: F403
from geopeg.data.repair import *  # noqa: F403
from geopeg.data.writer import *  # noqa: F403

__all__ = [name for module in (layout, locking, reader, repair, writer) for name in module.__all__]
