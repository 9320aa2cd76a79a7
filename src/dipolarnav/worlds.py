"""Random worlds and start poses, reproducible from a seed.

The public face of :mod:`dipolarnav.scenarios.worlds`: ``import dipolarnav.worlds``
gives that module itself; its ``__all__`` is re-exported here for the API docs."""

import sys

from .scenarios import worlds as _module
from .scenarios.worlds import *  # noqa: F403
from .scenarios.worlds import __all__  # noqa: F401

sys.modules[__name__] = _module
