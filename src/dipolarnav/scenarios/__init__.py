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

from ._builtin import NAMES, by_name, paper

__all__ = ["paper", "NAMES", "by_name"]
