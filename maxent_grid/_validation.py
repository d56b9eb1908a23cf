"""Validation helpers shared by every public entry point.

Each ``check_*`` function either returns a clean, read-only numpy array or raises a
``ValueError`` / ``TypeError`` whose message names the argument, what was received and the
rule that was broken, e.g. ``"temperature == -1.0, must be >= 0."``.  Validation happens at
the public boundary only; inner kernels trust their inputs.
"""

from __future__ import annotations

import functools
import numbers
import os
from typing import Any

import numpy as np

#: Absolute tolerance on "sums to one" checks (transition rows, distributions, policies).
SUM_TOLERANCE = 1e-9
#: Largest magnitude of a finite cost: sums of larger ones along a path overflow float64.
MAX_ABS_COST = 1e300
#: Largest temperature: ``tau * horizon * log(n_actions)`` must stay far from overflow.
MAX_TEMPERATURE = 1e250
#: Largest horizon (number of actions): time indices and path lengths are int64.
MAX_HORIZON = 2**63 - 1


def sum_tolerance(value: Any) -> float:
    """Tolerance on "sums to one" for probabilities given as ``value``.

    :data:`SUM_TOLERANCE` for float64 input (and for Python numbers and integer arrays);
    ``8 eps`` of the dtype for less precise floats (about 1e-6 for float32), whose rounding
    alone moves a sum of probabilities by up to half an ``eps``.  Callers renormalise such
    input in float64 after the check, so the stored probabilities sum to 1 to float64
    rounding.
    """
    dtype = getattr(value, "dtype", None)
    if dtype is not None and np.issubdtype(dtype, np.floating) and dtype.itemsize < 8:
        return max(SUM_TOLERANCE, 8.0 * float(np.finfo(dtype).eps))
    return SUM_TOLERANCE


def readonly(array: np.ndarray) -> np.ndarray:
    """A read-only view of ``array``; ``array``'s own flag is left alone (it may be the
    caller's array, which must stay writeable)."""
    if array.flags.writeable:
        array = array.view()
        array.flags.writeable = False
    return array


#: What the read-only containers of :func:`frozen_container` say when written into.
MSG_READ_ONLY = (
    "{what} is read-only (part of a frozen object); {copy}({what}) is a copy you can change."
)


def _refuse_write(self: Any, *args: Any, **kwargs: Any) -> None:
    raise TypeError(MSG_READ_ONLY.format(what=self._what, copy=self._copy))


class ReadOnlyDict(dict):
    """A ``dict`` that refuses every change (item assignment, deletion, ``update``, ...)
    with a ``TypeError`` naming it (``what``, e.g. ``"metadata['weights']"``).

    It is a real ``dict`` (``isinstance``, ``==``, ``json.dumps``, ``{**d}`` and ``dict(d)``
    work, the last two giving ordinary dicts), unlike :class:`types.MappingProxyType`, which
    cannot be pickled.  Pickling and deep copying give a read-only dict again.
    """

    __slots__ = ("_what",)
    _copy = "dict"
    __setitem__ = __delitem__ = __ior__ = _refuse_write
    clear = pop = popitem = setdefault = update = _refuse_write

    def __init__(self, items: Any = (), what: str = "this dict") -> None:
        dict.__init__(self, items)
        self._what = what

    def __reduce__(self) -> tuple:
        return (frozen_container, (dict(self), self._what))

    def __copy__(self) -> ReadOnlyDict:
        return self


class ReadOnlyList(list):
    """A ``list`` that refuses every change; see :class:`ReadOnlyDict`."""

    __slots__ = ("_what",)
    _copy = "list"
    __setitem__ = __delitem__ = __iadd__ = __imul__ = _refuse_write
    append = clear = extend = insert = pop = remove = reverse = sort = _refuse_write

    def __init__(self, items: Any = (), what: str = "this list") -> None:
        list.__init__(self, items)
        self._what = what

    def __reduce__(self) -> tuple:
        return (frozen_container, (list(self), self._what))

    def __copy__(self) -> ReadOnlyList:
        return self


def frozen_container(value: Any, what: str = "value") -> Any:
    """``value`` with every dict in it a :class:`ReadOnlyDict`, every list a
    :class:`ReadOnlyList` and every ndarray read-only (also inside tuples), recursively;
    ``what`` names it in the messages (``metadata``, then ``metadata['weights']``, ...).

    For free-form fields of frozen objects (a demonstration set's metadata): without it
    ``demos.metadata["x"] = 1`` changes a "frozen" object.  Equality with the plain
    containers is kept (``frozen_container({"a": [1]}) == {"a": [1]}``).
    """
    if isinstance(value, np.ndarray):
        return readonly(value)
    if isinstance(value, dict):
        return ReadOnlyDict(
            {k: frozen_container(v, f"{what}[{k!r}]") for k, v in value.items()}, what
        )
    if isinstance(value, list):
        return ReadOnlyList(
            [frozen_container(v, f"{what}[{i}]") for i, v in enumerate(value)], what
        )
    if isinstance(value, tuple) and not hasattr(value, "_fields"):
        return tuple(frozen_container(v, f"{what}[{i}]") for i, v in enumerate(value))
    return value


def _frozen_copy(value: Any) -> Any:
    """``value`` with every ndarray in it (also inside tuples, lists and dicts) read-only
    (read-only containers, :func:`frozen_container`, stay read-only)."""
    if isinstance(value, np.ndarray):
        return readonly(value)
    if isinstance(value, ReadOnlyDict | ReadOnlyList):
        return frozen_container(value, value._what)
    if isinstance(value, tuple) and not hasattr(value, "_fields"):
        return tuple(_frozen_copy(item) for item in value)
    if isinstance(value, list):
        return [_frozen_copy(item) for item in value]
    if isinstance(value, dict):
        return {key: _frozen_copy(item) for key, item in value.items()}
    return value


class FrozenArrays:
    """Pickling and copying for frozen dataclasses whose array fields are read-only.

    Derived arrays (sparse operators, kernel layouts) may be cached on an instance under
    names that start with an underscore.  A pickle or deep copy holds the public fields
    only: the caches are rebuilt on use (never stale, never trusted from a file), and every
    array field (also inside a tuple, list or dict field) is made read-only again, as the
    constructor leaves it.  Without this, an unpickled or deep-copied array would be
    writeable, and writing into it would silently change a "frozen" object.
    """

    __slots__ = ()

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}

    def __setstate__(self, state: dict) -> None:
        for name, value in state.items():
            object.__setattr__(self, name, _frozen_copy(value))


def scalar_of(value: Any) -> Any:
    """``value``, or the numpy scalar a 0-d numeric array holds (``np.array(3)`` ->
    ``np.int64(3)``; bool, integer, float and complex dtypes).

    A 0-d array is how numpy hands back a scalar from many reductions and indexings, so
    the scalar checks read it as the scalar it holds, under the scalar's own rules: a
    0-d bool array is refused where a bool is, a 0-d float array where an integer is
    needed.  Arrays with ``ndim >= 1`` (and 0-d object, text or date arrays) are returned
    as given, for the checks to refuse.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "biufc":
        return value[()]
    return value


def beyond_float64(value: Any) -> str | None:
    """What a real number is when float64 cannot hold it ("an integer of 1329 bits", "a
    longdouble"), else ``None``.

    ``float(10**400)`` raises ``OverflowError``, and a long double beyond float64 becomes
    ``inf`` with only a warning; infinities themselves (``float("inf")``) are held.
    """
    try:
        with np.errstate(over="raise"):
            as_float = float(value)
    except (OverflowError, FloatingPointError):
        as_float = None
    wide = isinstance(value, np.floating) and np.isfinite(value)  # e.g. a long double
    if as_float is not None and not (wide and not np.isfinite(as_float)):
        return None
    if isinstance(value, numbers.Integral):
        return f"an integer of {int(value).bit_length()} bits"
    return f"a {type(value).__name__}"


def check_scalar(
    value: Any,
    name: str,
    *,
    kind: type | tuple[type, ...] = numbers.Real,
    min_value: float | None = None,
    max_value: float | None = None,
    include_min: bool = True,
    include_max: bool = True,
) -> Any:
    """Check that ``value`` is a finite scalar of ``kind`` inside the given bounds.

    A 0-d numeric array is read as the numpy scalar it holds (:func:`scalar_of`) and
    checked, and returned, as that scalar: ``np.array(3)`` passes where ``3`` does, a 0-d
    bool array is refused as a bool is, a 0-d float array where an integer is needed as a
    float is.  An array with ``ndim >= 1`` is a ``TypeError``.
    """
    value = scalar_of(value)
    if kind is int:
        kind = numbers.Integral
    if isinstance(value, bool) or not isinstance(value, kind) or isinstance(value, np.ndarray):
        expected = "an integer" if kind is numbers.Integral else "a real number"
        raise TypeError(f"{name} must be {expected}, got {type(value).__name__} ({value!r}).")
    if kind is not numbers.Integral:
        what = beyond_float64(value)
        if what is not None:
            raise ValueError(f"{name} is {what}, too large for float64.")
        as_float = float(value)
        if not np.isfinite(as_float):
            raise ValueError(f"{name} == {value!r}, must be finite.")
    if min_value is not None:
        if (include_min and value < min_value) or (not include_min and value <= min_value):
            op = ">=" if include_min else ">"
            raise ValueError(f"{name} == {value!r}, must be {op} {min_value}.")
    if max_value is not None:
        if (include_max and value > max_value) or (not include_max and value >= max_value):
            op = "<=" if include_max else "<"
            raise ValueError(f"{name} == {value!r}, must be {op} {max_value}.")
    return value


def check_temperature(temperature: Any) -> float:
    """Temperature ``tau >= 0``; ``0`` selects the hard-min branch.

    A subnormal temperature (``0 < tau < 2.2e-308``) is rejected: ``1 / tau`` overflows,
    and ``0 * inf`` would make the policy NaN.  So is one above :data:`MAX_TEMPERATURE`,
    where ``V`` itself overflows within a few steps (NaN policies at ``1e307``).
    """
    tau = float(check_scalar(temperature, "temperature", min_value=0.0)) + 0.0  # -0.0 -> 0.0
    if tau > MAX_TEMPERATURE:
        raise ValueError(
            f"temperature == {tau!r} is too large: soft values grow by temperature * "
            f"log(n_actions) per step and overflow; use a temperature <= {MAX_TEMPERATURE:g} "
            "(one far above the costs already gives the uniform policy)."
        )
    if 0.0 < tau < np.finfo(np.float64).tiny:
        raise ValueError(
            f"temperature == {tau!r} is subnormal (1 / temperature overflows); use 0 for "
            "the hard minimum, or a temperature >= 2.2e-308."
        )
    return tau


def check_discount(discount: Any) -> float:
    """Discount in ``(0, 1]``."""
    return float(
        check_scalar(discount, "discount", min_value=0.0, max_value=1.0, include_min=False)
    )


def check_horizon(horizon: Any, *, allow_none: bool = False, name: str = "horizon") -> int | None:
    """Horizon: an integer in ``1..MAX_HORIZON`` (the number of actions; ``2**63 - 1``, the
    int64 range of time indices), or ``None`` where allowed; ``name`` is the argument's name
    in the messages.  A float (even ``10.0``, ``nan`` or ``inf``) is a ``TypeError``; a 0-d
    integer array is read as its integer (:func:`scalar_of`), a 0-d float one is refused.

    Whether the arrays of a horizon fit in memory is the caller's to check
    (:func:`check_memory`): the fused passes need far less than ``(H, S, A)`` arrays.
    """
    if horizon is None:
        if allow_none:
            return None
        raise TypeError(f"{name} must be an integer >= 1, got None.")
    horizon = scalar_of(horizon)  # a 0-d integer array is its integer
    if isinstance(horizon, numbers.Integral) and not isinstance(horizon, bool):
        if horizon < 1:
            raise ValueError(f"{name} == {horizon}, must be >= 1.")
        if horizon > MAX_HORIZON:
            raise ValueError(
                f"{name} == {horizon} is too large: must be <= 2**63 - 1 (time steps are "
                "int64), and no computation of that many steps could finish anyway."
            )
        return int(horizon)
    raise TypeError(f"{name} must be an integer >= 1, got {type(horizon).__name__} ({horizon!r}).")


def format_bytes(n_bytes: float) -> str:
    """``n_bytes`` in human units, e.g. ``"1.5 GiB"``."""
    value = float(n_bytes)
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        if value < 1024.0 or unit == "EiB":
            return f"{value:.0f} bytes" if unit == "bytes" else f"{value:.3g} {unit}"
        value /= 1024.0
    return f"{value:.3g} EiB"  # pragma: no cover


#: Where Linux states the machine's memory (``MemTotal``) and swap (``SwapTotal``).
MEMINFO_PATH = "/proc/meminfo"


def _meminfo_fields(path: str | None = None) -> dict[str, int]:
    """``MemTotal`` and ``SwapTotal`` of ``path`` (default :data:`MEMINFO_PATH`) in bytes,
    those of them the file states (none where it is missing or ``MemTotal`` is not > 0)."""
    path = MEMINFO_PATH if path is None else path
    fields = {}
    try:
        with open(path, encoding="ascii", errors="replace") as handle:
            for line in handle:
                key, _, rest = line.partition(":")
                parts = rest.split()
                if key in ("MemTotal", "SwapTotal") and parts and parts[0].isdigit():
                    unit = parts[1].lower() if len(parts) > 1 else "kb"
                    fields[key] = int(parts[0]) * (1024 if unit == "kb" else 1)
    except OSError:
        return {}
    if fields.get("MemTotal", 0) <= 0:
        return {}
    return fields


#: Where Linux lists the control groups of this process, and where their files live.
CGROUP_PATH = "/proc/self/cgroup"
CGROUP_ROOT = "/sys/fs/cgroup"
#: A control-group limit at or above this many bytes means "no limit" (cgroup v1 writes
#: ``PAGE_COUNTER_MAX`` pages, about ``2**63``; v2 writes ``max``).
_NO_CGROUP_LIMIT = 2**62


def _read_limit(path: str) -> int | None:
    """The byte count in a control-group limit file, ``None`` for "max", a huge value,
    a missing file or text that is no number."""
    try:
        with open(path, encoding="ascii", errors="replace") as handle:
            text = handle.read().strip()
    except OSError:
        return None
    if not text.isdigit():  # "max", or nothing readable
        return None
    value = int(text)
    return value if value < _NO_CGROUP_LIMIT else None


def _tightest(directories: list[str], name: str) -> int | None:
    """The smallest limit ``name`` among ``directories`` (a group and its ancestors)."""
    limits = [_read_limit(os.path.join(d, name)) for d in directories]
    limits = [limit for limit in limits if limit is not None]
    return min(limits) if limits else None


def _ancestors(root: str, group: str) -> list[str]:
    """``root + group`` and each parent directory of it up to ``root``: a limit set on any
    of them applies.  (Inside a container the group is usually ``/``: just ``root``.)"""
    parts = [part for part in group.strip().split("/") if part]
    return [os.path.join(root, *parts[:depth]) for depth in range(len(parts), -1, -1)]


def _cgroup_limit_bytes(host_swap: int) -> int | None:
    """The memory plus swap this process's control group allows, in bytes, or ``None``.

    Read once per (:data:`CGROUP_PATH`, :data:`CGROUP_ROOT`, ``host_swap``): a dozen small
    files take about 0.1 ms, much of a small problem's solve, and a group's limits are
    set when its container starts.
    """
    return _cgroup_limit_cached(CGROUP_PATH, CGROUP_ROOT, host_swap)


@functools.lru_cache(maxsize=8)
def _cgroup_limit_cached(cgroup_path: str, cgroup_root: str, host_swap: int) -> int | None:
    """:func:`_cgroup_limit_bytes` for the given files.

    cgroup v2 (a line ``0::/path`` of :data:`CGROUP_PATH`): ``memory.max`` plus
    ``memory.swap.max`` (the host's swap where that says ``max``).  cgroup v1 (a line
    ``N:...memory...:/path``): ``memory.memsw.limit_in_bytes`` (memory and swap together)
    where swap is accounted, else ``memory.limit_in_bytes`` plus the host's swap.  Each is
    the smallest limit over the group and its ancestors.
    """
    try:
        with open(cgroup_path, encoding="ascii", errors="replace") as handle:
            lines = handle.read().splitlines()
    except OSError:
        return None
    limits = []
    for line in lines:
        fields = line.split(":", 2)
        if len(fields) != 3:
            continue
        _, controllers, group = fields
        if controllers == "":  # cgroup v2, one unified hierarchy
            directories = _ancestors(cgroup_root, group)
            memory = _tightest(directories, "memory.max")
            if memory is not None:
                swap = _tightest(directories, "memory.swap.max")
                limits.append(memory + (host_swap if swap is None else min(swap, host_swap)))
        elif "memory" in controllers.split(","):  # cgroup v1, the memory hierarchy
            directories = _ancestors(os.path.join(cgroup_root, "memory"), group)
            memory = _tightest(directories, "memory.limit_in_bytes")
            both = _tightest(directories, "memory.memsw.limit_in_bytes")
            if both is not None:
                limits.append(both)
            elif memory is not None:
                limits.append(memory + host_swap)
    return min(limits) if limits else None


def _machine_memory_and_swap(fields: dict[str, int]) -> int | None:
    """The machine's memory plus swap from ``/proc/meminfo``'s ``fields``, else physical
    memory from ``os.sysconf``, else ``None``."""
    if "MemTotal" in fields:
        return fields["MemTotal"] + fields.get("SwapTotal", 0)
    try:
        total = int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):  # not POSIX
        return None
    return total if total > 0 else None


def _limit_owner(limit: int) -> str:
    """Who sets ``limit`` (a :func:`memory_limit`), for messages: the machine or the
    container."""
    group = _cgroup_limit_bytes(_meminfo_fields().get("SwapTotal", 0))
    return "this container (its control group)" if group == limit else "this machine"


def memory_limit() -> int | None:
    """The most memory a single run may use, in bytes: physical memory plus swap, or a
    container's limit where that is smaller.

    The machine: ``MemTotal`` and ``SwapTotal`` of ``/proc/meminfo`` where that file exists
    (Linux); else physical memory from ``os.sysconf`` (``SC_PAGE_SIZE * SC_PHYS_PAGES``,
    swap unknown).  A container: the memory (and swap) limit of this process's control
    group, cgroup v1 or v2, read from :data:`CGROUP_ROOT` (``/proc/meminfo`` shows the
    host's memory inside a container, where going beyond the group's limit gets the
    process killed rather than a ``MemoryError``).  ``None`` where neither is known: no
    limit (:func:`check_memory` then checks only the address space).  An allocation
    beyond what is free still fails with a :func:`memory_error` where the caller catches
    ``MemoryError``.

    Returns
    -------
    int or None
        The smaller of the machine's memory plus swap and the control group's limit, in
        bytes; ``None`` where unknown.
    """
    fields = _meminfo_fields()
    machine = _machine_memory_and_swap(fields)
    group = _cgroup_limit_bytes(fields.get("SwapTotal", 0))
    if group is not None and (machine is None or group < machine):
        return group
    return machine


def check_memory(n_bytes: int, name: str, value: Any, what: str, hint: str = "") -> None:
    """Refuse work that cannot fit in memory, naming the argument that asks for it.

    Numpy's own errors for such sizes ("Maximum allowed dimension exceeded", an
    ``OverflowError``) name no argument, so every entry point that allocates per-step or
    per-path arrays calls this first.

    Parameters
    ----------
    n_bytes : int
        The bytes ``what`` would need (an exact Python integer).
    name : str
        The argument that sets the size, e.g. ``"horizon"``.
    value : object
        Its value, shown as ``name == value``.
    what : str
        What would need the memory, e.g. ``"the solution's values"``.
    hint : str, optional
        Ends the message (say what to use instead), e.g. ``"; use a smaller horizon"``.

    Raises
    ------
    ValueError
        If ``n_bytes`` exceeds :func:`memory_limit` (physical memory plus swap) or the
        address space (``numpy.intp``'s largest value).
    """
    limit = int(np.iinfo(np.intp).max)
    machine = memory_limit()
    if machine is not None:
        limit = min(limit, machine)
    if n_bytes > limit:
        raise memory_error(n_bytes, name, value, what, hint)


def memory_error(n_bytes: int, name: str, value: Any, what: str, hint: str = "") -> ValueError:
    """The ``ValueError`` of :func:`check_memory`; raise it also where an allocation that
    passed the check fails all the same (a ``MemoryError``: other programs hold memory)."""
    machine = memory_limit()
    needed = format_bytes(n_bytes)
    if machine is None:
        than = "more than this process can address"
    else:
        have = format_bytes(machine)
        if have == needed:  # "1.46 MiB, more than the 1.46 MiB": show the bytes
            needed, have = f"{n_bytes:,} bytes", f"{machine:,} bytes"
        than = f"more than the {have} of memory and swap {_limit_owner(machine)} allows"
    return ValueError(
        f"{name} == {value!r} is too large: {what} would need {needed}, "
        f"{than} (or than is free){hint}."
    )


def check_flag(value: Any, name: str) -> bool:
    """``value`` as a bool: ``True``/``False``, a numpy bool, or the integers 0 and 1.

    Truthiness is not a flag: the string ``"False"`` is truthy, and ``2``, ``None`` or
    ``nan`` say nothing, so they are refused with a ``TypeError`` naming ``name``.  The
    integers 0 and 1 mean what they say, so they are accepted (every flag of the package
    reads them alike).  A 0-d bool or integer array is read as the scalar it holds
    (:func:`scalar_of`).
    """
    value = scalar_of(value)
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, numbers.Integral) and value in (0, 1):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {value!r}.")


#: The floating-point types a caller may ask results in (CONVENTIONS.md: "float64 unless
#: the caller asks for float32").
RESULT_DTYPES = (np.dtype(np.float64), np.dtype(np.float32))


def check_dtype(dtype: Any, name: str = "dtype") -> np.dtype:
    """The precision a caller asks its results in: ``numpy.float64`` or ``numpy.float32``.

    Anything ``numpy.dtype`` reads as one of them will do (``np.float32``, ``"float32"``,
    ``"f4"``, ``float``); ``None`` is numpy's default, float64.  Another type (float16,
    an integer type, a big-endian float) is a ``ValueError``, and what is no dtype at all a
    ``TypeError``, both naming ``name``.
    """
    if isinstance(dtype, bool | np.bool_):
        raise TypeError(f"{name} must be np.float64 or np.float32, got {dtype!r}.")
    try:
        resolved = np.dtype(dtype)
    except (TypeError, ValueError):
        raise TypeError(
            f"{name} == {dtype!r} is not a numpy dtype; give np.float64 (the default) or "
            "np.float32."
        ) from None
    if resolved not in RESULT_DTYPES:
        what = resolved.name if resolved.isnative else f"{resolved.str!r}, a non-native byte order"
        raise ValueError(
            f"{name} == {what}: results come in float64 (the default) or float32, in native "
            "byte order (float32 halves the memory of the returned arrays; every step is "
            "still computed in float64)."
        )
    return np.dtype(resolved.name)


def store_as(out: np.ndarray, values: np.ndarray, what: str) -> None:
    """``out[...] = values``, refusing a finite value that ``out``'s float32 cannot hold.

    A float64 value beyond float32's range (about ``3.4e38``) would become ``inf``, which
    the package reads as "forbidden", so it is a ``ValueError`` naming ``what`` and the way
    out (``dtype=np.float64``) instead.
    """
    if out.dtype == values.dtype:
        out[...] = values
        return
    with np.errstate(over="ignore"):
        out[...] = values
    overflow = np.isinf(out) & np.isfinite(values)
    if overflow.any():
        largest = float(np.max(np.abs(values[overflow])))
        raise ValueError(
            f"{what} reach {largest:.3g}, beyond the range of float32 "
            f"({float(np.finfo(out.dtype).max):.3g}): dtype={out.dtype.name} would turn them "
            "into infinities, which mean forbidden; ask for dtype=np.float64 (the default)."
        )


def as_dtype(values: np.ndarray, dtype: np.dtype, what: str) -> np.ndarray:
    """``values`` in ``dtype`` (itself when it already is), checked as :func:`store_as`."""
    if values.dtype == dtype:
        return values
    out = np.empty(values.shape, dtype=dtype)
    store_as(out, values, what)
    return out


def check_name(value: Any, name: str = "name") -> str | None:
    """An optional name: a ``str`` or ``None`` (a ``TypeError`` naming ``name`` otherwise)."""
    if value is not None and not isinstance(value, str):
        raise TypeError(f"{name} must be a str or None, got {type(value).__name__} ({value!r}).")
    return value


def _holds_text(array: np.ndarray) -> bool:
    """Whether ``array`` (``np.asarray`` of the input) holds text: a str or bytes dtype, or
    str / bytes objects in an object array (a mixture such as ``[1, "2", 10**400]``)."""
    if array.dtype.kind in "SU":
        return True
    if array.dtype == object:
        return any(isinstance(item, str | bytes) for item in array.ravel().tolist())
    return False


def as_float_array(value: Any, name: str) -> np.ndarray:
    """Convert to a float64 array, with a clear error for non-numeric input.

    Text is not a number: a string, or a list holding strings (``[["1", "2"]]``), is a
    ``TypeError``, although numpy would parse it.  So is a masked array (``numpy.ma``)
    with a masked entry: converting it would silently drop the mask, so give
    ``value.filled(x)`` with the number the masked entries stand for (``np.inf`` for a
    forbidden cost, say).  A masked array with nothing masked (``np.ma.masked_invalid``
    of a clean array, say) is read for its data.
    """
    if isinstance(value, np.ma.MaskedArray):
        if np.ma.getmaskarray(value).any():
            raise TypeError(
                f"{name} is a masked array; its mask would be dropped silently. Give "
                f"{name}.filled(value) with the number the masked entries stand for (e.g. "
                "np.inf for a forbidden cost), or np.asarray(...) to ignore the mask."
            )
        value = np.ma.getdata(value)  # nothing masked: the data are the values
    if isinstance(value, np.ndarray) and value.dtype == object:
        raise TypeError(f"{name} must be a numeric array, got an object array.")
    if not isinstance(value, np.ndarray):
        try:
            value = np.asarray(value)
        except ValueError:  # a ragged nested sequence is no array at all
            raise TypeError(
                f"{name} must be a numeric array of a regular shape, got a ragged nested "
                "sequence (rows of different lengths)."
            ) from None
    if _holds_text(value):
        raise TypeError(
            f"{name} must be a numeric array, got text (strings are not parsed as numbers)."
        )
    complex_values = np.iscomplexobj(value)
    if complex_values:
        raise TypeError(f"{name} must be real, got complex values.")
    try:
        with np.errstate(over="raise"):  # a long double beyond float64 is not +inf
            array = np.asarray(value, dtype=np.float64)
    except (OverflowError, FloatingPointError):  # Python integers, long doubles
        raise ValueError(f"{name} holds a number too large for float64.") from None
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name} must be a numeric array: {error}") from None
    return array


def check_shape(array: np.ndarray, shape: tuple[int | None, ...], name: str, what: str) -> None:
    """Raise unless ``array.shape`` matches ``shape`` (``None`` entries match anything)."""
    ok = array.ndim == len(shape) and all(
        want is None or got == want for got, want in zip(array.shape, shape, strict=True)
    )
    if not ok:
        pretty = (
            "("
            + ", ".join("*" if s is None else str(s) for s in shape)
            + ("," if len(shape) == 1 else "")
            + ")"
        )
        raise ValueError(f"{name} has shape {array.shape}, expected {pretty} ({what}).")


def check_no_nan(array: np.ndarray, name: str) -> None:
    """Raise if ``array`` holds a NaN, naming the first offending index."""
    bad = np.isnan(array)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} contains NaN (first at index {index}).")


def _refuse_booleans(
    value: Any, name: str, hint: str = "a cost is a number (give cost * mask)"
) -> None:
    """A boolean array (or list of booleans) is a mask, not a cost (or weight)."""
    if isinstance(value, np.ndarray):
        boolean = value.dtype == np.bool_
    elif isinstance(value, list | tuple):
        try:
            items = np.asarray(value, dtype=object).ravel()
        except ValueError:  # ragged: as_float_array names it
            return
        boolean = any(isinstance(v, bool | np.bool_) for v in items)
    else:
        boolean = isinstance(value, bool | np.bool_)
    if boolean:
        raise TypeError(f"{name} holds booleans; {hint}.")


def cost_steps(cost: Any) -> int | None:
    """The length of the time axis of a 3-D (time-varying) ``cost``, else ``None``.

    Anything that is not a 3-D array (ragged lists included) gives ``None``, and
    :func:`check_cost` then reports what is wrong with it.
    """
    try:
        shape = np.shape(cost)
    except ValueError:
        return None
    return int(shape[0]) if len(shape) == 3 else None


def check_cost(
    cost: Any, n_states: int, n_actions: int, name: str = "cost", *, steps: int | None = None
) -> np.ndarray:
    """A cost of shape ``(S,)`` (state cost) or ``(S, A)``, broadcast to ``(S, A)``.

    With ``steps`` (a finite horizon ``H``), a time-varying cost ``c_t(s, a)`` of shape
    ``(H, S, A)`` is accepted too and returned as it is.  ``+inf`` means "forbidden"; NaN
    and ``-inf`` are errors, and so is a boolean array (a mask is not a cost: say what a
    True costs).
    """
    _refuse_booleans(cost, name)
    array = as_float_array(cost, name)
    if array.ndim == 1:
        check_shape(array, (n_states,), name, "n_states,) or (n_states, n_actions")
        checked, array = array, np.broadcast_to(array[:, None], (n_states, n_actions))
    elif array.ndim == 3 and steps is not None:
        check_shape(
            array,
            (steps, n_states, n_actions),
            name,
            "horizon, n_states, n_actions: a time-varying cost c_t(s, a) for t < horizon",
        )
        checked = array
    else:
        what = "n_states, n_actions"
        if steps is not None:
            what += "), or (horizon, n_states, n_actions"
        check_shape(array, (n_states, n_actions), name, what)
        checked = array
    with np.errstate(invalid="ignore"):
        if np.abs(checked).max(initial=0.0) <= MAX_ABS_COST:  # the common case, in one pass
            return array
    check_no_nan(array, name)
    if np.isneginf(array).any():
        index = tuple(int(i) for i in np.argwhere(np.isneginf(array))[0])
        raise ValueError(f"{name} contains -inf (first at index {index}); costs must be > -inf.")
    _check_cost_magnitude(array, name)
    return array


def _check_cost_magnitude(array: np.ndarray, name: str) -> None:
    """Finite entries within ``+-MAX_ABS_COST`` (``+inf``, "forbidden", is allowed)."""
    huge = np.isfinite(array) & (np.abs(array) > MAX_ABS_COST)
    if huge.any():
        index = tuple(int(i) for i in np.argwhere(huge)[0])
        raise ValueError(
            f"{name}[{', '.join(map(str, index))}] == {float(array[index])!r}: finite costs must "
            f"lie within +-{MAX_ABS_COST:g} (sums of larger ones along a path overflow)."
        )


def linear_cost(features: np.ndarray, weights: np.ndarray, name: str = "weights") -> np.ndarray:
    """``features @ weights`` for finite features and weights, as a checked cost.

    Finite inputs whose product overflows would give ``+inf`` ("forbidden") or ``-inf``
    without a word; this raises instead, naming ``name`` and the first entry.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        cost = features @ weights
    bad = ~np.isfinite(cost) | (np.abs(cost) > MAX_ABS_COST)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} too large: the cost features @ {name} at {index} is "
            f"{float(cost[index])!r}, beyond the +-{MAX_ABS_COST:g} a finite cost may take "
            f"(largest |{name}| is {float(np.max(np.abs(weights))):g})."
        )
    return cost


def check_terminal_cost(terminal_cost: Any, n_states: int) -> np.ndarray:
    """Terminal cost ``c_T`` of shape ``(S,)``; ``None`` means zero; ``+inf`` forbids a state."""
    if terminal_cost is None:
        return np.zeros(n_states)
    _refuse_booleans(terminal_cost, "terminal_cost")
    array = as_float_array(terminal_cost, "terminal_cost")
    check_shape(array, (n_states,), "terminal_cost", "n_states,")
    check_no_nan(array, "terminal_cost")
    if np.isneginf(array).any():
        raise ValueError("terminal_cost contains -inf; terminal costs must be > -inf.")
    _check_cost_magnitude(array, "terminal_cost")
    return array


def check_distribution(value: Any, n_states: int, name: str) -> np.ndarray:
    """A probability vector of shape ``(S,)``: non-negative, summing to 1."""
    array = as_float_array(value, name)
    check_shape(array, (n_states,), name, "n_states,")
    check_no_nan(array, name)
    if (array < 0).any():
        first = int(np.argwhere(array < 0)[0, 0])
        raise ValueError(
            f"{name} has a negative probability {float(array[first])!r} at state {first}."
        )
    total = array.sum()
    tolerance = sum_tolerance(value)
    if not abs(total - 1.0) <= tolerance:
        raise ValueError(f"{name} sums to {float(total)!r}, must sum to 1.")
    if tolerance > SUM_TOLERANCE:  # float32 input: renormalised in float64
        array = array / total
    return array


def check_features(
    features: Any,
    n_states: int | None = None,
    n_actions: int | None = None,
    name: str = "features",
) -> np.ndarray:
    """Finite features of shape ``(S, d)`` (state features) or ``(S, A, d)``.

    With ``n_states`` / ``n_actions`` the leading dimensions must match the MDP.
    """
    array = as_float_array(features, name)
    ok = array.ndim in (2, 3)
    if ok and n_states is not None:
        ok = array.shape[0] == n_states and (
            array.ndim == 2 or n_actions is None or array.shape[1] == n_actions
        )
    if not ok:
        s = "n_states" if n_states is None else str(n_states)
        a = "n_actions" if n_actions is None else str(n_actions)
        raise ValueError(
            f"{name} has shape {array.shape}, expected ({s}, n_features) or ({s}, {a}, n_features)."
        )
    check_no_nan(array, name)
    if not np.isfinite(array).all():
        raise ValueError(f"{name} contains inf; features must be finite.")
    return array


def check_rng(rng: Any) -> np.random.Generator:
    """An explicit source of randomness: an int seed or a ``numpy.random.Generator``
    (a 0-d integer array is read as its seed, :func:`scalar_of`)."""
    if isinstance(rng, np.random.Generator):
        return rng
    rng = scalar_of(rng)
    if isinstance(rng, numbers.Integral) and not isinstance(rng, bool):
        if rng < 0:
            raise ValueError(f"rng == {int(rng)}, an int seed must be >= 0.")
        return np.random.default_rng(int(rng))
    raise TypeError(
        f"rng must be an int seed or a numpy.random.Generator, got {type(rng).__name__}."
    )


#: Most state-action entries a finite-horizon backward pass is allowed to touch
#: (``horizon * n_states * n_actions``, times the number of models solved at once): about
#: 1.8e13, days of computing.  A larger horizon is refused up front instead of running
#: for ever (or failing deep inside numpy on an index that overflows int64).
MAX_BACKUP_ENTRIES = 2**44

#: A horizon whose backward pass is beyond :data:`MAX_BACKUP_ENTRIES`.
MSG_HORIZON_TOO_LONG = (
    "{name} == {horizon} is too large: the backward pass makes {horizon} backups of "
    "n_states * n_actions = {per_step} entries{models} ({total:.3g} in all), beyond the "
    "{limit:.3g} (2**44) this library attempts; use a smaller {name}, or horizon=None for "
    "the stationary (discounted or first-exit) form where the function offers it."
)


def check_horizon_size(
    horizon: int,
    n_states: int,
    n_actions: int,
    *,
    name: str = "horizon",
    n_models: int = 1,
    stored_per_step: int = 0,
    what: str = "the values, Q-values and policy",
) -> None:
    """Raise ``ValueError`` if a finite ``horizon`` (already checked ``>= 1``) is too large.

    Too large means: the backward pass (``horizon`` backups of ``n_states * n_actions``
    entries, for each of ``n_models`` models) goes beyond :data:`MAX_BACKUP_ENTRIES`, or,
    with ``stored_per_step`` (float64 numbers kept for each of the ``horizon + 1`` steps),
    the kept arrays exceed the machine's memory and swap
    (:func:`maxent_grid._validation.check_memory`, whose message this is).  The messages
    name ``name`` and state the work or the memory needed.
    """
    per_step = max(n_states * n_actions, 1)
    total = horizon * per_step * n_models
    if total > MAX_BACKUP_ENTRIES:
        raise ValueError(
            MSG_HORIZON_TOO_LONG.format(
                name=name,
                horizon=horizon,
                per_step=per_step,
                models=f", for each of {n_models} models" if n_models > 1 else "",
                total=float(total),
                limit=float(MAX_BACKUP_ENTRIES),
            )
        )
    if stored_per_step:
        n_steps = horizon + 1
        check_memory(
            8 * stored_per_step * n_steps,
            name,
            horizon,
            f"keeping {what} of every step ({stored_per_step} float64 numbers per step, for "
            f"{n_steps} steps)",
            f"; use a smaller {name}",
        )
