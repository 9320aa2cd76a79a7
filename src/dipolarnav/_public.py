"""The public classes name their public namespace: they pickle, and show, by the path a user
imports them from (``dipolarnav.Scenario``, ``dipolarnav.fleet.FleetOutcome``), not by the
private module that defines them (``dipolarnav.scenarios._scenario``), so that moving a class
between private modules does not break the pickles written before.

Each public namespace that re-exports classes from private modules (``dipolarnav``,
``dipolarnav.fleet``) calls ``publish(globals())`` once, at the end of its ``__init__``; a
class exported by both takes the last call's namespace, ``dipolarnav`` (whose ``__init__``
imports ``dipolarnav.fleet`` first). ``tests/test_pickle.py`` checks every exported class.
A published class's source is in :data:`HOMES` (``inspect.getsource`` looks for it in the
namespace's file, and does not find it).
"""

from __future__ import annotations

import inspect
import sys

__all__ = ["HOMES", "publish"]

#: Each published class and the private module that defines it (where its source and its
#: docstring examples are).
HOMES: dict[type, str] = {}


def publish(namespace: dict[str, object]) -> None:
    """Give every class of a public namespace's ``__all__`` that namespace as ``__module__``.

    Parameters
    ----------
    namespace : dict
        The globals of the namespace's ``__init__`` (``globals()``): its ``__name__``, such as
        ``"dipolarnav"``, its ``__all__``, each name's object, and optionally ``_ALIASES``,
        the old names kept as thin aliases of a class published under its own name
        (``FleetScenario`` of ``Scenario``), which pickles find through the alias.

    Raises
    ------
    RuntimeError
        If a class is exported under another name than its own (pickle looks it up by its
        ``__qualname__``, and would not find it).
    """
    public, names = namespace["__name__"], namespace["__all__"]
    aliases = namespace.get("_ALIASES", ())
    for name in names:
        cls = namespace.get(name)
        if name in aliases:  # an old name of a class published under its own
            continue
        if not inspect.isclass(cls) or not cls.__module__.startswith("dipolarnav"):
            continue
        if cls.__qualname__ != name:  # pickle looks the class up by its qualified name
            raise RuntimeError(f"{public}.{name} is {cls.__module__}.{cls.__qualname__}")
        home = HOMES.setdefault(cls, cls.__module__)
        # doctest finds a module's examples only in the classes whose __module__ is that
        # module: list the class in its home's __test__, so its examples (and its methods')
        # are still run by doctest.testmod(home).
        sys.modules[home].__dict__.setdefault("__test__", {})[name] = cls
        _resolve_annotations(cls, home)
        cls.__module__ = public


def _resolve_annotations(cls: type, home: str) -> None:
    """Evaluate the class's own string annotations (``from __future__ import annotations``)
    in its home module, where their names are: :func:`typing.get_type_hints` evaluates them
    in the module ``__module__`` names, the public namespace, which lacks ``np``, ``Any``,
    ``Path`` (``NameError``). A name the home module does not hold at run time (imported
    for type checkers only) is left as written, as ``get_type_hints`` at home would fail on
    it too."""
    annotations = cls.__dict__.get("__annotations__")
    if not annotations:
        return
    names, local = vars(sys.modules[home]), dict(vars(cls))
    resolved = {}
    for key, value in annotations.items():
        if isinstance(value, str):
            try:
                value = eval(value, names, local)  # noqa: S307 (our own annotations)
            except Exception:  # noqa: BLE001 (a name for type checkers only: keep the text)
                pass
        resolved[key] = value
    cls.__annotations__ = resolved
