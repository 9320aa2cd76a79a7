"""Attitude kinematics and the vehicle model (docs/mathematics.md, "State, frames and model").

The public face of :mod:`dipolarnav.model.kinematics`: ``import dipolarnav.kinematics``
gives that module itself; its ``__all__`` is re-exported here for the API docs."""

import sys

from .model import kinematics as _module
from .model.kinematics import *  # noqa: F403
from .model.kinematics import __all__  # noqa: F401

sys.modules[__name__] = _module
