"""The interactive 3D viewer of a run, one vehicle's or a fleet's: one self-contained HTML file.

The public face of :mod:`dipolarnav.figures.viewer`: ``import dipolarnav.viewer``
gives that module itself; its ``__all__`` is re-exported here for the API docs."""

import sys

from .figures import viewer as _module
from .figures.viewer import *  # noqa: F403
from .figures.viewer import __all__  # noqa: F401

sys.modules[__name__] = _module
