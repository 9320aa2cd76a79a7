"""The rules every parameter obeys, and the documented limits of a run.

One function per rule, used by the classes (:class:`World`, :class:`Sphere`,
:class:`DipolarField`, :class:`DipolarController`, :class:`Scenario`) and so by the
scenario-file reader, which builds them: a value is refused with the same line whichever
way it was given. Each function raises :class:`DipolarNavError` with a message
``"NAME: must be ..."``.

The limits are those of double precision: lengths whose squares (and products of squares)
stay finite, an exponent ``k`` whose ``1/k`` and ``k log|p - p_d|^2`` stay finite, a
number of steps that the compiled kernel's integers and the sample times hold exactly,
and recordings that fit in memory.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._errors import DipolarNavError

__all__ = [
    "as_points",
    "BYTES_PER_SAMPLE", "K_MAX", "K_MIN", "MAX_LENGTH", "MAX_RECORDED_SAMPLES", "MAX_STEPS",
    "MIN_RADIUS", "check_exponent", "check_gains", "check_length", "check_number",
    "check_recording", "check_steps", "describe", "recorded_samples", "recording_bytes",
    "check_flag", "check_choice", "check_path", "check_strings", "shown",
]

#: Largest coordinate or radius. The field squares distances (and multiplies the squares of
#: many obstacles, in logarithms); (2 * 1e150)**2 = 4e300 is still finite.
MAX_LENGTH = 1e150
#: Smallest positive radius: its square, 1e-300, is still a normal double.
MIN_RADIUS = 1e-150
#: The field exponent's range: beyond it 1/k, k log(gamma) or V itself leave double precision
#: for every distance a world can have (the start-time check,
#: :func:`dipolarnav.model._field.flat_field_problem`, catches the values that are flat where the
#: vehicle starts).
K_MIN, K_MAX = 1e-6, 1e6
#: Most RK4 steps in one run (about a day of the compiled kernel at ~1 us a step; the kernel
#: counts steps in 64-bit integers and sample times are steps * time_step).
MAX_STEPS = 10**11
#: Most samples a run may record (states, commands, V, clearance, nearest, yaw rate, time).
MAX_RECORDED_SAMPLES = 10**8
#: Bytes one recorded sample takes: 6 + 4 + 4 doubles of buffers, its time, its nearest index.
BYTES_PER_SAMPLE = 8 * (6 + 4 + 4 + 1) + 4


def describe(value: Any) -> str:
    """A value as a message shows it (long integers by their number of digits)."""
    if isinstance(value, bool | np.bool_):
        return f"the boolean {str(bool(value)).lower()}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, int | np.integer) and abs(int(value)) > 10**20:
        return f"an integer of {_digits(abs(int(value)))} digits"
    try:
        text = repr(value)
    except ValueError:  # it holds an integer of more digits than Python converts
        return f"a {type(value).__name__} holding an integer of more than 4300 digits"
    return text if len(text) <= 60 else text[:57] + "..."


def shown(value: Any) -> str:
    """``repr(value)``, as messages have always shown a wrong string or list, unless that
    fails or is too long (an integer of more than 4300 digits): then :func:`describe`."""
    try:
        text = repr(value)
    except ValueError:
        return describe(value)
    return text if len(text) <= 200 else describe(value)


def _digits(n: int) -> int:
    """The number of decimal digits of ``n >= 1``, without converting it to text (Python
    refuses integers of more than 4300 digits)."""
    digits = int(n.bit_length() * math.log10(2)) + 1  # the count, or one more
    return digits - 1 if n < 10 ** (digits - 1) else digits


def check_flag(value: Any, name: str, *, allow_none: bool = False) -> bool | None:
    """A yes-or-no option: ``True`` or ``False`` (NumPy's booleans too; ``None`` where
    ``allow_none``, meaning "decide for me").

    Raises
    ------
    DipolarNavError
        ``"NAME: must be true or false, got array([1., 2.])"`` (an array's truth value is
        ambiguous; a string or a number is not a flag).
    """
    if value is None and allow_none:
        return None
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise DipolarNavError(f"{name}: must be true or false{' (or None)' if allow_none else ''}, "
                          f"got {describe(value)}")


def check_path(value: Any, name: str):
    """A path given as a string or an ``os.PathLike``, as a :class:`pathlib.Path`.

    Raises
    ------
    DipolarNavError
        ``"NAME: must be a path (a str or os.PathLike), got 3"``.
    """
    import os
    from pathlib import Path

    if isinstance(value, str) and value and "\0" not in value:
        return Path(value)
    if isinstance(value, os.PathLike) and not isinstance(value, bytes):
        try:
            text = os.fspath(value)
        except TypeError:
            text = None
        if isinstance(text, str) and text and "\0" not in text:
            return Path(text)
    raise DipolarNavError(f"{name}: must be a path (a non-empty str or os.PathLike), got "
                          f"{describe(value)}")


def check_strings(value: Any, name: str) -> list[str]:
    """A sequence of strings (key paths, say) as a list; a string alone is not one.

    Raises
    ------
    DipolarNavError
        ``"NAME: must be a list of strings, got 3"``.
    """
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray | set | tuple):
        raise DipolarNavError(f"{name}: must be a list of strings, got {describe(value)}")
    items = list(value)
    bad = [v for v in items if not isinstance(v, str)]
    if bad:
        raise DipolarNavError(f"{name}: must be a list of strings, got {describe(bad[0])} in it")
    return items


def check_index(i: Any, n: int, what: str, error: type[DipolarNavError] = DipolarNavError
                ) -> int:
    """``i`` as a vehicle's index ``0 <= i < n`` (negative ones from the end), or one
    ``error`` line naming what is wrong with it (``what``: "this fleet of", ...)."""
    if isinstance(i, bool) or not isinstance(i, int | np.integer):
        raise error(f"vehicle: an index must be an integer, got {i!r}")
    if not -n <= i < n:
        raise error(f"vehicle: {i} is not a vehicle of {what} {n} (0 to {n - 1})")
    return int(i) % n


def check_choice(value: Any, name: str, choices: Sequence[str]) -> str:
    """One of the strings ``choices`` (an array, a huge integer, ``None`` named, not
    compared element-wise or converted).

    Raises
    ------
    DipolarNavError
        ``"NAME: must be one of 'a', 'b', got ..."``.
    """
    if not isinstance(value, str) or value not in choices:
        raise DipolarNavError(f"{name}: must be one of {', '.join(map(repr, choices))}, got "
                              f"{describe(value)}")
    return value


def _is_number(value: Any) -> bool:
    return (isinstance(value, int | float | np.integer | np.floating)
            and not isinstance(value, bool | np.bool_))


def as_points(value: Any, name: str, width: int = 3, *, max_ndim: int | None = 2) -> np.ndarray:
    """``value`` as a float array of shape ``(width,)`` or ``(N, width)`` (any leading
    dimensions with ``max_ndim=None``; not checked for
    finiteness: the callers say what a non-finite entry means for them).

    Raises
    ------
    DipolarNavError
        For anything that is not numbers of that shape (strings, tables, huge integers).
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise DipolarNavError(f"{name}: must be numbers of shape ({width},) or (N, {width}), got "
                              f"{describe(value)}") from None
    if arr.shape[-1:] != (width,) or (max_ndim is not None and arr.ndim > max_ndim):
        raise DipolarNavError(f"{name} must have shape ({width},) or (N, {width}), got {arr.shape}")
    return arr


def check_number(value: Any, name: str, *, bound: str = "positive") -> float:
    """``value`` as a float: a real number (not a string, not a boolean), finite, and
    ``bound`` (``"positive"``, ``"non-negative"`` or ``""``).

    Raises
    ------
    DipolarNavError
        ``"NAME: must be a number, got the string '4'"``, ``"NAME: must be finite ..."``,
        ``"NAME: must be positive, got -1"``.
    """
    if not _is_number(value):
        raise DipolarNavError(f"{name}: must be a number, got {describe(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise DipolarNavError(f"{name}: must be finite (at most {np.finfo(float).max:.3g}), "
                              f"got {describe(value)}") from None
    if not math.isfinite(x):
        raise DipolarNavError(f"{name}: must be finite, got {x}")
    if bound == "positive" and x <= 0:
        raise DipolarNavError(f"{name}: must be positive, got {x:g}")
    if bound == "non-negative" and x < 0:
        raise DipolarNavError(f"{name}: must be non-negative, got {x:g}")
    return x


def check_length(value: Any, name: str, *, bound: str = "positive") -> float:
    """A length (radius or coordinate): :func:`check_number`, at most :data:`MAX_LENGTH` in
    size and, if positive, at least :data:`MIN_RADIUS`."""
    x = check_number(value, name, bound=bound)
    if abs(x) > MAX_LENGTH:
        raise DipolarNavError(f"{name}: {x:.6g} is beyond the largest length the field "
                              f"represents ({MAX_LENGTH:g}; its squares must stay finite)")
    if 0 < x < MIN_RADIUS and bound == "positive":
        raise DipolarNavError(f"{name}: {x:.6g} is below the smallest radius the field "
                              f"represents ({MIN_RADIUS:g}; its square must stay a normal "
                              f"number)")
    return x


def check_exponent(value: Any, name: str = "k") -> float:
    """The field exponent ``k``: a positive number within [:data:`K_MIN`, :data:`K_MAX`]."""
    k = check_number(value, name, bound="positive")
    if not K_MIN <= k <= K_MAX:
        raise DipolarNavError(f"{name}: must be between {K_MIN:g} and {K_MAX:g} (outside, the "
                              f"field is flat in double precision), got {k:g}")
    return k


def check_gains(value: Any, name: str = "k_phi", *,
                allow_infinite: bool = False) -> tuple[float, float, float]:
    """Gains or bounds for the three attitude channels: one positive number (for all three)
    or three; with ``allow_infinite``, ``inf`` (no bound) too."""
    def one(v: Any, where: str) -> float:
        if allow_infinite and isinstance(v, float | np.floating) and float(v) == math.inf:
            return math.inf
        return check_number(v, where)

    if _is_number(value):
        x = one(value, name)
        return (x, x, x)
    if isinstance(value, str) or not isinstance(value, Sequence | np.ndarray):
        raise DipolarNavError(f"{name}: must be 1 or 3 positive numbers, got {describe(value)}")
    values = list(np.asarray(value, dtype=object).ravel()) if isinstance(value, np.ndarray) \
        else list(value)
    if len(values) == 1:
        x = one(values[0], name)
        return (x, x, x)
    if len(values) != 3:
        raise DipolarNavError(f"{name}: must be 1 or 3 positive numbers, got {len(values)}")
    return tuple(one(v, f"{name}[{i}]") for i, v in enumerate(values))


def check_steps(duration: float, time_step: float, name: str = "duration") -> int:
    """The number of RK4 steps in ``duration`` (rounded up), at most :data:`MAX_STEPS`."""
    ratio = duration / time_step  # both finite and positive: at most inf, never NaN
    if not ratio - 1e-9 <= MAX_STEPS:
        raise DipolarNavError(
            f"{name}: {duration:g} s in steps of {time_step:g} s is {ratio:.3g} steps; a run "
            f"takes at most {MAX_STEPS:.3g} (shorten the duration or lengthen the time step)")
    return int(math.ceil(ratio - 1e-9))


def recorded_samples(n_steps: int, record_every: int | None) -> int:
    """Samples a run of ``n_steps`` records: every ``record_every``-th step, and the end."""
    if record_every is None:
        return 2
    return n_steps // min(record_every, n_steps + 1) + 2


def recording_bytes(n_steps: int, record_every: int | None, *, runs: int = 1) -> int:
    """Bytes the recorded samples of ``runs`` runs of ``n_steps`` take."""
    return recorded_samples(n_steps, record_every) * runs * BYTES_PER_SAMPLE


def check_recording(n_steps: int, record_every: int | None, *, runs: int = 1,
                    noun: str = "runs") -> int:
    """Bytes the recording of ``runs`` runs needs; refused beyond :data:`MAX_RECORDED_SAMPLES`.

    ``noun`` names what is counted in the message (``"vehicles"`` for a fleet).

    Raises
    ------
    DipolarNavError
        ``"record_every: recording every step of 1e+10 steps takes 1e+10 samples (1240 GB);
        ..."``, with the ``record_every`` that would fit.
    """
    samples = recorded_samples(n_steps, record_every) * runs
    if samples > MAX_RECORDED_SAMPLES:
        every = record_every or 1
        fit = math.ceil(n_steps * runs / max(MAX_RECORDED_SAMPLES - 2 * runs, 1))
        what = "every step" if every == 1 else f"every {every} steps"
        runs_text = f" of {runs} {noun}" if runs > 1 else ""
        raise DipolarNavError(
            f"record_every: recording {what} of {n_steps:.3g} steps{runs_text} takes "
            f"{samples:.3g} samples ({samples * BYTES_PER_SAMPLE / 1e9:.3g} GB); a run records "
            f"at most {MAX_RECORDED_SAMPLES:.3g} ({MAX_RECORDED_SAMPLES * BYTES_PER_SAMPLE / 1e9:.3g}"
            f" GB): use record_every {fit} or more (--record-every in the CLI), or shorten the "
            f"duration")
    return samples * BYTES_PER_SAMPLE
