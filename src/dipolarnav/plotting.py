"""Figures of a simulated trajectory (Matplotlib, no display needed).

The public face of :mod:`dipolarnav.figures.plotting`: ``import dipolarnav.plotting``
gives that module itself; its ``__all__`` is re-exported here for the API docs."""

import sys

from .figures import plotting as _module
from .figures.plotting import *  # noqa: F403
from .figures.plotting import __all__  # noqa: F401

sys.modules[__name__] = _module
