"""Ready-made scenarios (:func:`paper`, :func:`by_name`).

This folder holds everything that makes a scenario: the types (one vehicle's and a fleet's),
their files and schema, the built-in scenarios and the world and fleet generators.

Examples
--------
>>> from dipolarnav import scenarios
>>> s = scenarios.paper()
>>> s.world.radius, len(s.world.obstacles)
(150.0, 3)
"""

from ..model._world import Pose, Sphere, World  # noqa: F401 (importable from here, as before)
from ._builtin import NAMES, by_name, paper
from ._scenario import Scenario  # noqa: F401

__all__ = ["paper", "NAMES", "by_name"]
