"""Validation helpers of :mod:`maxent_grid.continuous` (vectors, per-step matrices, PD checks).

Every helper either returns a clean float64 array or raises a ``ValueError`` / ``TypeError``
whose message names the argument, what was received and the rule that was broken.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from .._validation import (
    MAX_HORIZON,
    _frozen_copy,
    _holds_text,
    as_float_array,
    check_scalar,
    scalar_of,
)

#: Relative tolerance of the symmetry check of cost matrices.
SYMMETRY_RTOL = 1e-8
#: Largest absolute time: times (``start_time + t``) are int64.
MAX_TIME = MAX_HORIZON

MSG_NOT_PD = "{name} is not positive definite (smallest eigenvalue {value:.6g}{where}); {hint}"
MSG_NOT_SYMMETRIC = "{name} is not symmetric (max |M - M^T| = {value:.3g}{where})."


def check_finite(array: np.ndarray, name: str) -> None:
    """Raise if ``array`` holds NaN or +-inf, naming the first offending index."""
    bad = ~np.isfinite(array)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        what = "NaN" if np.isnan(array[index]) else "inf"
        raise ValueError(f"{name} contains {what} (first at index {index}); it must be finite.")


MSG_BOOLEAN_ARRAY = (
    "{name} {what}; it must be a real (float) array, not booleans (a mask is not a number): "
    "give np.asarray({name}, dtype=float) if the 0/1 values are meant."
)


def as_real_array(value: Any, name: str) -> np.ndarray:
    """:func:`~maxent_grid._validation.as_float_array`, refusing ``None`` and booleans too.

    numpy converts ``None`` (also inside a list, ``[None, 1.0]``) to NaN; here it is a
    ``TypeError`` naming ``name``.  So is a boolean: a bool array (``np.eye(2, dtype=bool)``),
    a list holding ``True``/``False`` or a bare bool, which numpy would read as 0/1, the way
    :func:`~maxent_grid._validation.check_scalar` refuses a bool where a number is needed.
    Finiteness is the caller's to check (the solvers pass diverged, non-finite trial states
    through costs and dynamics on purpose).
    """
    if value is None:
        raise TypeError(f"{name} must be a numeric array, got None.")
    if isinstance(value, bool | np.bool_):
        raise TypeError(MSG_BOOLEAN_ARRAY.format(name=name, what=f"is a bool ({value!r})"))
    if isinstance(value, np.ndarray) and value.dtype == np.bool_:
        raise TypeError(MSG_BOOLEAN_ARRAY.format(name=name, what="has dtype bool"))
    if isinstance(value, list | tuple):
        try:
            items = np.asarray(value, dtype=object)
        except ValueError:  # ragged: as_float_array names it
            items = None
        if items is not None:
            entries = items.ravel().tolist()
            if any(item is None for item in entries):
                raise TypeError(f"{name} must be a numeric array, got None entries.")
            if any(isinstance(item, bool | np.bool_) for item in entries):
                raise TypeError(MSG_BOOLEAN_ARRAY.format(name=name, what="holds booleans"))
    return as_float_array(value, name)


def callback_array(value: Any, which: str, expected: str) -> np.ndarray:
    """What a user function returned, as a float64 array.

    ``which`` names the function ("the stage function of FunctionCost") and ``expected``
    what it must return ("the next state of shape (3,)").  ``None``,
    text, complex values and non-numeric objects are a ``TypeError`` (numpy would turn
    ``None`` into NaN, parse ``"1.5"`` and drop an imaginary part with only a warning); a
    number too large for float64 is a ``ValueError``.  Shapes and finiteness are the
    caller's to check.
    """
    # the common cases first, with no scan: called once per stage and step in iLQR
    if isinstance(value, float | np.floating):
        return np.asarray(value, dtype=np.float64)
    if isinstance(value, np.ndarray) and value.dtype.kind in "fiub":
        return np.asarray(value, dtype=np.float64)
    what = None
    array = None
    if value is None:
        what = "None"
    elif isinstance(value, str | bytes):
        what = f"text ({value!r})"
    else:
        try:
            array = np.asarray(value)
        except ValueError:
            what = "a ragged nested sequence"
        else:
            if _holds_text(array):
                what = "text"
            elif np.iscomplexobj(array):
                what = "complex values"
            elif array.dtype == object and any(item is None for item in array.ravel().tolist()):
                what = "None entries"
    if what is None:
        try:
            with np.errstate(over="raise"):
                return np.asarray(array, dtype=np.float64)
        except (OverflowError, FloatingPointError):
            raise ValueError(f"{which} returned a number too large for float64.") from None
        except (TypeError, ValueError):
            what = f"a {type(value).__name__}"
    raise TypeError(f"{which} returned {what}, expected real numbers ({expected}).")


def check_start_time(value: Any, horizon: int) -> int:
    """An absolute start time ``>= 0`` whose last time ``start_time + horizon - 1`` is an
    int64 (:data:`MAX_TIME`, ``2**63 - 1``)."""
    start_time = check_int(value, "start_time", min_value=0)
    last = start_time + horizon - 1
    if last > MAX_TIME:
        raise ValueError(
            f"start_time == {start_time} is too large: the last time start_time + horizon - 1 "
            f"== {last} (horizon {horizon}) must be <= 2**63 - 1 (times are int64)."
        )
    return start_time


def check_vector(value: Any, name: str, size: int | None = None) -> np.ndarray:
    """A finite 1-D float vector, of length ``size`` when given (booleans refused, as in
    :func:`as_real_array`)."""
    array = as_real_array(value, name)
    if array.ndim != 1 or (size is not None and array.shape[0] != size):
        want = f"({size},)" if size is not None else "(n,)"
        raise ValueError(f"{name} has shape {array.shape}, expected {want}.")
    check_finite(array, name)
    return array


def check_sequence(
    value: Any,
    name: str,
    horizon: int | None,
    tail: tuple[int, ...],
    what: str,
) -> np.ndarray:
    """A time-invariant array of shape ``tail`` or per-step arrays ``(horizon,) + tail``.

    Returns an array of shape ``(horizon,) + tail`` (a broadcast view for the time-invariant
    form).  With ``horizon=None`` the leading length is free (time-varying arrays of any
    length are returned as given, time-invariant ones with a leading axis of length 1).
    Booleans are refused (:func:`as_real_array`).
    """
    array = as_real_array(value, name)
    check_finite(array, name)
    if array.shape == tail:
        if horizon is None:
            return array[None]
        return np.broadcast_to(array, (horizon,) + tail)
    if array.ndim == len(tail) + 1 and array.shape[1:] == tail:
        if horizon is not None and array.shape[0] != horizon:
            raise ValueError(
                f"{name} has shape {array.shape}: per-step arrays need a leading axis of "
                f"length horizon == {horizon}, got {array.shape[0]}."
            )
        return array
    shape = "(" + ", ".join(str(s) for s in tail) + ("," if len(tail) == 1 else "") + ")"
    lead = "horizon" if horizon is None else str(horizon)
    per_step = "(" + ", ".join([lead] + [str(s) for s in tail]) + ")"
    raise ValueError(
        f"{name} has shape {array.shape}, expected {shape} or per-step {per_step} ({what})."
    )


def check_symmetric(array: np.ndarray, name: str) -> None:
    """Raise unless every matrix in the stack ``array (..., n, n)`` is symmetric."""
    gap = np.abs(array - np.swapaxes(array, -1, -2))
    scale = max(1.0, float(np.abs(array).max(initial=0.0)))
    if gap.size and gap.max() > SYMMETRY_RTOL * scale:
        index = np.unravel_index(int(np.argmax(gap)), gap.shape)[:-2]
        where = f" at step {int(index[0])}" if index else ""
        raise ValueError(MSG_NOT_SYMMETRIC.format(name=name, value=float(gap.max()), where=where))


def check_positive_definite(array: np.ndarray, name: str, hint: str) -> None:
    """Raise unless every matrix in the stack ``array (..., m, m)`` is positive definite."""
    if array.size == 0:
        return
    transposed = np.swapaxes(array, -1, -2)
    with np.errstate(over="ignore"):
        symmetric = 0.5 * (array + transposed)
    if not np.isfinite(symmetric).all():  # finite entries near float64's max: halve first
        symmetric = 0.5 * array + 0.5 * transposed
    eig = np.linalg.eigvalsh(symmetric)
    smallest = eig[..., 0]
    if not (smallest > 0).all():
        index = np.unravel_index(
            int(np.argmin(np.where(np.isnan(smallest), -np.inf, smallest))), smallest.shape
        )
        where = f" at step {int(index[0])}" if smallest.ndim else ""
        raise ValueError(
            MSG_NOT_PD.format(name=name, value=float(smallest.min()), where=where, hint=hint)
        )


def check_int(value: Any, name: str, *, min_value: int = 0) -> int:
    """An integer ``>= min_value`` (bools rejected; a 0-d integer array is its integer,
    as in :func:`maxent_grid._validation.scalar_of`)."""
    value = scalar_of(value)
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} ({value!r}).")
    if value < min_value:
        raise ValueError(f"{name} == {value}, must be >= {min_value}.")
    return int(value)


def check_positive(value: Any, name: str) -> float:
    """A finite real number ``> 0``."""
    return float(check_scalar(value, name, min_value=0.0, include_min=False))


def check_states(value: Any, name: str, n_state: int) -> np.ndarray:
    """Finite states ``(..., n_state)`` (booleans refused, as in :func:`as_real_array`)."""
    array = as_real_array(value, name)
    if array.shape[-1:] != (n_state,):
        raise ValueError(f"{name} has shape {array.shape}, expected (..., {n_state}).")
    check_finite(array, name)
    return array


def frozen(array: Any) -> np.ndarray:
    """A read-only float64 *copy* of ``array``.

    Objects keep their own copies of the arrays they are given: a caller that edits its
    array afterwards must not change the model (nor bypass its checks), and the caller's
    array keeps its own ``writeable`` flag.
    """
    out = np.array(array, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


class ReadOnlyArraysOnLoad:
    """Pickling and copying that keep an object's array attributes read-only.

    Costs and dynamics hold :func:`frozen` copies of their arrays; numpy unpickles (and
    deep-copies) arrays as writeable, so without this a restored model could be edited in
    place, bypassing its checks.  Every attribute is kept (private ones hold real state,
    e.g. a user function); arrays, also inside tuples, lists and dicts, are made read-only.
    """

    __slots__ = ()

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update({name: _frozen_copy(value) for name, value in state.items()})


def check_time_index(t: Any, n_steps: int, owner: str) -> int | np.ndarray:
    """Integer times ``t`` (an int or an integer array) inside ``0 .. n_steps - 1``.

    ``owner`` names what is indexed ("LinearDynamics", "TrackingCost 'lane'").  Without
    the check a negative time would silently wrap around to the last step.
    """
    if isinstance(t, int | np.integer) and not isinstance(t, bool):  # the common case, fast
        if not 0 <= t < n_steps:
            raise ValueError(
                f"t == {int(t)} is outside the times 0..{n_steps - 1} that {owner} is defined for."
            )
        return t
    index = np.asarray(t)
    if index.dtype.kind not in "iu":
        raise TypeError(
            f"t must be an integer time (or an array of them), got {index.dtype} ({t!r}); "
            f"{owner} has per-step terms indexed by absolute time."
        )
    if index.size:
        low, high = int(index.min()), int(index.max())
        if low < 0 or high >= n_steps:
            bad = low if low < 0 else high
            raise ValueError(
                f"t == {bad} is outside the times 0..{n_steps - 1} that {owner} is defined for."
            )
    return index


def check_step(value: Any, name: str, n_steps: int) -> int:
    """A time step ``0 <= t < n_steps`` (an integer; bools rejected)."""
    t = check_int(value, name)
    if t >= n_steps:
        raise ValueError(f"{name} == {t}, must be in 0..{n_steps - 1}.")
    return t
