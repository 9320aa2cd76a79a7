"""The one-line warning about a given ``k`` that is not certified, for one vehicle or a fleet:
what ``dipolarnav run`` and ``validate`` print and ``dipolarnav sweep`` logs (once per world).

The criterion is :func:`dipolarnav.model._certify.uncertified_goals` for both kinds: the
search of ``k = "auto"`` run at the given ``k`` finds spurious minima for the goal (a
fleet: for some vehicle's goal, with its radius, in the static world). What differs is only
what is said: which vehicles, and what ``"auto"`` would fly (a coordinated fleet's floor
included, :data:`~dipolarnav.scenarios._scenario.FLEET_AUTO_K`).
"""

from __future__ import annotations

from ..model._certify import uncertified_goals
from ._scenario import Scenario

__all__ = ["FLEET_K_CHECKS", "uncertified_k_warning"]

#: A given fleet ``k`` is checked against the goals of at most this many vehicles (about
#: 10 ms a goal): the warning says when not every goal was checked.
FLEET_K_CHECKS = 64


def uncertified_k_warning(s: Scenario) -> str | None:
    """The one-line warning for a given ``k`` that is not certified
    (:func:`~dipolarnav.model._certify.uncertified_goals`): for one vehicle's goal, or for
    the goals of a fleet's first :data:`FLEET_K_CHECKS` vehicles.

    Parameters
    ----------
    s : Scenario

    Returns
    -------
    str or None
        ``None`` when ``k`` is ``"auto"``, or when the search finds no spurious minimum.
    """
    if s.k_source == "auto":
        return None
    if s.n > 1:
        return _fleet_warning(s)
    bad = uncertified_goals(s.world, [(s.goal, s.vehicle_radius)], s.eps, s.k,
                            field_kind=s.field_kind)
    if not bad:
        return None
    found = bad[0][1]
    cert = s.k_certificate()
    minima = f"{found} spurious minim{'um' if found == 1 else 'a'}"
    would = (f'field.k = "auto" would use k = {cert.k:g}' if cert.k is not None else
             f"no k of the grid ({', '.join(f'{k:g}' for k in cert.grid)}) is certified either")
    return (f"field.k = {s.k:g} is not certified for this world (the search found {minima}, "
            f"a numerical search, not a proof); {would}")


def _fleet_warning(f: Scenario) -> str | None:
    checked = min(f.n, FLEET_K_CHECKS)
    bad = [i for i, _ in uncertified_goals(
        f.world, [(v.goal, v.radius) for v in f.vehicles[:checked]], f.eps, f.k,
        field_kind=f.field_kind)]
    if not bad:
        return None
    shown = ", ".join(map(str, bad[:10])) + (f" and {len(bad) - 10} more" if len(bad) > 10 else "")
    auto = f.replace(k="auto")
    ks = [auto.vehicle_k(i) for i in bad]
    low, high = min(ks), max(ks)
    would = f'field.k = "auto" would fly k = {low:g}' + (f" to {high:g}" if high > low else "")
    would += " for them"
    of = f" of the first {checked}" if checked < f.n else ""
    return (f"field.k = {f.k:g} is not certified for the goals of vehicles {shown}{of} (the "
            f"search found spurious minima of their static fields, a numerical search, not a "
            f"proof); {would}")
