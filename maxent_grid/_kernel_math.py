"""Scalar primitives of the compiled kernels: bit casts, fused multiply-add, tagged memory
access, and vectorisable ``exp`` and ``log``.

Imported only by the optional numba modules (:mod:`maxent_grid._kernels` and the generated
:mod:`maxent_grid._fused`), never by ``import maxent_grid``.

Every fused multiply-add here is explicit (:func:`fma`), and no kernel is compiled with a
fast-math flag (not even ``contract``, which numba passes on to every callee that sets
none of its own): the general softmin of ``_kernels`` and the generated per-shape kernels
of ``_fused`` give the same bits, and their ``Q`` is the numpy path's.
"""

from __future__ import annotations

import warnings

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic


def _probe() -> int:  # pragma: no cover - compiled only to ask numba for a cache locator
    return 0


def _cache_available() -> bool:
    """Whether numba can cache compiled kernels for this file: it needs a writable
    ``__pycache__`` beside the package, a writable user cache or ``NUMBA_CACHE_DIR``.
    (A read-only install with a read-only home made every ``cache=True`` decoration raise
    "cannot cache function ...: no locator available".)"""
    try:
        njit(cache=True)(_probe)
    except RuntimeError:
        return False
    return True


#: Whether the kernels are cached on disk; without a cache each process compiles them
#: again (about a minute on first use), which a warning says once.
CACHE = _cache_available()
if not CACHE:
    warnings.warn(
        "numba finds no writable cache directory for maxent_grid's kernels, so each process "
        "compiles them again (about a minute); set NUMBA_CACHE_DIR to a writable directory.",
        RuntimeWarning,
        stacklevel=2,
    )

#: Compile options of kernels whose arithmetic must be exactly as written (no fast-math
#: flag at all: every fused multiply-add is an explicit :func:`fma`).
EXACT_JIT = dict(cache=CACHE, nogil=True, error_model="numpy")

_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_SQRT2 = 1.4142135623730951


@intrinsic
def int_as_float(typingctx, bits):
    """Reinterpret the bits of an int64 as a float64 (vectorisable)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@intrinsic
def float_as_int(typingctx, value):
    """Reinterpret the bits of a float64 as an int64 (vectorisable)."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


@intrinsic
def fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (``llvm.fma.f64``; vectorisable)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fnty = ir.FunctionType(double, [double, double, double])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


def _tbaa_tag(module: ir.Module, name: str):
    """A TBAA access tag for a scalar type ``name`` under this module's root."""
    root = module.add_metadata([ir.MetaDataString(module, "maxent_grid kernel memory")])
    node = module.add_metadata(
        [ir.MetaDataString(module, name), root, ir.Constant(ir.IntType(64), 0)]
    )
    return module.add_metadata([node, node, ir.Constant(ir.IntType(64), 0)])


def _tagged_load(tag: str):
    """An intrinsic ``load(array, index)``: ``array[index]`` (no wraparound, no bounds
    check) whose load carries the TBAA type ``tag``."""

    @intrinsic
    def load(typingctx, array, index):
        sig = array.dtype(array, types.intp)

        def codegen(context, builder, signature, args):
            ary = context.make_array(signature.args[0])(context, builder, args[0])
            value = builder.load(builder.gep(ary.data, [args[1]], inbounds=True))
            value.set_metadata("tbaa", _tbaa_tag(builder.module, tag))
            return value

        return sig, codegen

    return load


def _tagged_store(tag: str):
    """An intrinsic ``store(array, index, value)``: ``array[index] = value`` (no
    wraparound, no bounds check) whose store carries the TBAA type ``tag``."""

    @intrinsic
    def store(typingctx, array, index, value):
        sig = types.none(array, types.intp, array.dtype)

        def codegen(context, builder, signature, args):
            ary = context.make_array(signature.args[0])(context, builder, args[0])
            ptr = builder.gep(ary.data, [args[1]], inbounds=True)
            builder.store(args[2], ptr).set_metadata("tbaa", _tbaa_tag(builder.module, tag))
            return context.get_dummy_value()

        return sig, codegen

    return store


# Three kinds of kernel memory that never alias one another, by construction: what a loop
# only reads (input), what it only writes (output) and what it updates in place
# (accumulator).  With every access of a loop tagged, LLVM vectorises it without run-time
# overlap checks (with plain indexing it gives up when a loop writes more than about five
# arrays).
load_input = _tagged_load("kernel input")
store_output = _tagged_store("kernel output")
load_accumulator = _tagged_load("kernel accumulator")
store_accumulator = _tagged_store("kernel accumulator")


def tagged_access(tag: str):
    """``(load, store)`` intrinsics for one more kind of kernel memory, ``tag``.

    Sound only when every tagged access of a kernel to a given array uses one kind (or
    is untagged, which LLVM treats as possibly aliasing anything), and arrays of different
    kinds never overlap: TBAA lets LLVM reorder accesses of different kinds freely.
    """
    return _tagged_load(tag), _tagged_store(tag)


#: ``1.5 * 2**52``: adding it to a float of magnitude below ``2**51`` rounds the sum to an
#: integer, held in the low bits of the sum's mantissa (the "shifter" of table methods).
_SHIFTER = 6755399441055744.0
_SHIFTER_BITS = 0x4338000000000000
#: ``2**(j/4)`` for ``j = 0 .. 3``, as the bits of the nearest float64.
_QUARTER_POWERS = (
    0x3FF0000000000000,
    0x3FF306FE0A31B715,
    0x3FF6A09E667F3BCD,
    0x3FFAE89F995AD3AD,
)
#: Smallest ``n = round(4 x log2(e))`` for which ``exp(x) = 2**(n/4) exp(r)`` is computed:
#: ``n = -4087`` is ``2**-1022 * 2**(1/4) * exp(r)``, ``|r| <= ln(2)/8``, a normal number.
_MIN_QUARTER_EXPONENT = -4087.0
#: Coefficients of ``x**8 .. x**2`` of a degree-8 polynomial for ``exp`` on
#: ``[-ln(2)/8, ln(2)/8]`` (``1 + x + x**2 q(x)``, ``q`` the Chebyshev fit of
#: ``(exp(x) - 1 - x) / x**2`` by mpmath.chebyfit): relative error below 1.3e-17.
_EXP_COEFFICIENTS = (
    2.480520787066671e-05,
    0.00019844890461827338,
    0.0013888888752986513,
    0.008333333197428445,
    0.04166666666667942,
    0.1666666666667942,
    0.5,
)
_C8, _C7, _C6, _C5, _C4, _C3, _C2 = _EXP_COEFFICIENTS
_Q0, _Q1, _Q2, _Q3 = _QUARTER_POWERS


@njit(inline="always", **EXACT_JIT)
def exp_nonpositive(x):
    """``exp(x)`` for ``x <= 0`` within 2 ulp; 0 where ``exp(x) < 2**-1021.875`` (about
    2.4e-308, ``x < -708.31``) and for ``x = -inf``.

    Reduction ``x = (n/4) ln 2 + r``, ``n = round(4 x log2(e))`` by the shifter,
    ``|r| <= ln(2)/8`` (Cody-Waite, in two parts); ``exp(r)`` by a degree-8 polynomial in
    Horner form; ``2**(n/4) = 2**floor(n/4) * 2**(j/4)``, ``j = n mod 4``, assembled exactly
    from the bits of a four-entry table (chosen by selects, which vectorise: a table in
    memory would be a gather).  Each step was chosen for the vectorised kernels' throughput:
    it takes 12 multiply-class operations, against 16 of a Taylor polynomial of degree 12
    on ``|r| <= ln(2)/2``: 0.54 against 0.65 ns per exponential on one Zen 4 core, and
    3-4% off a whole backup at N = 1000.  Measured worst error: 1.91 ulp (against 2.0).

    Results that would be subnormal are flushed to zero instead of computed: a
    floating-point operation with a subnormal result takes a slow microcode path on x86
    cores, and at small temperatures most actions' exponentials underflow (a backup at
    temperature 1e-6 took 1.45 times as long with subnormal exponentials).  In a softmin
    these terms sit beside the minimum's ``exp(0) = 1``, so the values do not change;
    policy entries below 2.4e-308 become 0.  ``exp(0) = 1`` exactly.
    """
    t = fma(x, 4.0 * _LOG2E, _SHIFTER)
    n = t - _SHIFTER
    r = fma(-n, 0.25 * _LN2_HI, x)  # exact (Sterbenz): n ln(2)/4 is within 2x of x
    r = fma(-n, 0.25 * _LN2_LO, r)
    p = fma(_C8, r, _C7)
    p = fma(p, r, _C6)
    p = fma(p, r, _C5)
    p = fma(p, r, _C4)
    p = fma(p, r, _C3)
    p = fma(p, r, _C2)
    p = fma(p, r, 1.0)
    p = fma(p, r, 1.0)
    quarters = float_as_int(t) - _SHIFTER_BITS  # n as an integer
    j = quarters & 3
    low = _Q1 if (j & 1) != 0 else _Q0
    high = _Q3 if (j & 1) != 0 else _Q2
    table = high if (j & 2) != 0 else low
    normal = n >= _MIN_QUARTER_EXPONENT  # false for -inf (and NaN)
    whole = (quarters >> 2) if normal else np.int64(0)  # keeps the product normal
    result = p * int_as_float(table + (whole << 52))
    return result if normal else 0.0


@njit(inline="always", **EXACT_JIT)
def log_normal(x):
    """``log(x)`` for a positive, normal, finite ``x``, within about 2 ulp.

    ``x = m 2**e`` with ``m`` in ``[sqrt(1/2), sqrt(2))`` and
    ``log m = 2 atanh(f)``, ``f = (m - 1)/(m + 1)``, ``|f| < 0.172`` (11 odd terms).
    """
    bits = float_as_int(x)
    e = (bits >> 52) - 1023
    m = int_as_float((bits & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000)
    big = np.float64(m > _SQRT2)
    m = m * (1.0 - 0.5 * big)
    ef = np.float64(e) + big
    f = (m - 1.0) / (m + 1.0)
    f2 = f * f
    p = 1.0 / 21.0
    p = fma(p, f2, 1.0 / 19.0)
    p = fma(p, f2, 1.0 / 17.0)
    p = fma(p, f2, 1.0 / 15.0)
    p = fma(p, f2, 1.0 / 13.0)
    p = fma(p, f2, 1.0 / 11.0)
    p = fma(p, f2, 1.0 / 9.0)
    p = fma(p, f2, 1.0 / 7.0)
    p = fma(p, f2, 1.0 / 5.0)
    p = fma(p, f2, 1.0 / 3.0)
    return fma(ef, _LN2_HI, 2.0 * f + fma(2.0 * f * f2, p, ef * _LN2_LO))


@njit(inline="always", **EXACT_JIT)
def softmin_value(shift, temperature, total):
    """``shift - temperature * log(total)``, or ``+inf`` when ``total`` is 0 (no finite
    entry in the row)."""
    return fma(-temperature, log_normal(total), shift) if total > 0.0 else np.inf
