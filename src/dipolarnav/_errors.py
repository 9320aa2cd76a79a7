"""Exceptions raised by dipolarnav.

All of them are :class:`ValueError` subclasses, so that callers who only care
about "bad input" can catch ``ValueError``.
"""

from __future__ import annotations

__all__ = ["DipolarNavError", "FlatFieldWarning", "FreeSpaceError", "ScenarioError"]


class DipolarNavError(ValueError):
    """Base class of the errors dipolarnav raises for bad input."""


class FreeSpaceError(DipolarNavError):
    """A point is not in free space: it lies in (or on) an obstacle or outside the workspace.

    The message names the obstacle (by index and centre) or the workspace boundary.
    """


class ScenarioError(DipolarNavError):
    """A scenario (a Python object or a TOML file) is invalid.

    ``problems`` holds one line per problem, each naming the key path; ``str(err)``
    joins them with newlines.
    """

    def __init__(self, problems: str | list[str]):
        if isinstance(problems, str):
            problems = [problems]
        self.problems: list[str] = list(problems)
        super().__init__("\n".join(self.problems))


class FlatFieldWarning(UserWarning):
    """The field is numerically flat where the run starts (see
    :meth:`dipolarnav.Scenario.flat_field_warning`): the run would not mean what it says."""


def outside_stacklevel() -> int:
    """The ``stacklevel`` of :func:`warnings.warn` that names the caller's line outside this
    package (the user's), however many of the package's frames lie between (``dn.simulate``
    and the engine it picks, for instance)."""
    import sys
    from pathlib import Path

    package = str(Path(__file__).resolve().parent)
    frame, level = sys._getframe(1), 1
    while frame is not None and str(Path(frame.f_code.co_filename).resolve()).startswith(package):
        frame, level = frame.f_back, level + 1
    return level
