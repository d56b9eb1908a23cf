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

import math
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
#: again (about 30 s on first use), which a warning says once.
CACHE = _cache_available()
if not CACHE:
    warnings.warn(
        "numba finds no writable cache directory for maxent_grid's kernels, so each process "
        "compiles them again (about 30 s); set NUMBA_CACHE_DIR to a writable directory.",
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


#: Smallest exponent ``n`` of ``exp(x) = p 2**n`` (``p`` in ``[0.707, 1.415]``) for which
#: the result is computed: ``p 2**-1021`` is a normal number.  Smaller ones give 0.
_MIN_NORMAL_EXPONENT = -1021.0


@njit(inline="always", **EXACT_JIT)
def exp_nonpositive(x):
    """``exp(x)`` for ``x <= 0`` within about 1 ulp; 0 where ``exp(x) < 2**-1021.5``
    (about 3.2e-308, ``x < -708.05``) and for ``x = -inf``.

    Cody-Waite reduction ``x = n ln 2 + r``, ``|r| <= ln(2)/2``, a degree-12 Taylor
    polynomial (truncation < 2e-17) in Horner form, times ``2**n``.  Results that would be
    subnormal are flushed to zero instead of computed: a floating-point operation with a
    subnormal result takes a slow microcode path on x86 cores, and at small temperatures
    most actions' exponentials underflow (a backup at temperature 1e-6 took 1.45 times as
    long with subnormal exponentials).  In a softmin these terms sit beside the minimum's
    ``exp(0) = 1``, so the values do not change; policy entries below 3.2e-308 become 0.
    """
    x = max(x, -745.5)
    n = math.floor(fma(x, _LOG2E, 0.5))
    r = fma(-n, _LN2_HI, x)
    r = fma(-n, _LN2_LO, r)
    p = 2.08767569878680989792e-09
    p = fma(p, r, 2.50521083854417187751e-08)
    p = fma(p, r, 2.75573192239858906526e-07)
    p = fma(p, r, 2.75573192239858906526e-06)
    p = fma(p, r, 2.48015873015873015873e-05)
    p = fma(p, r, 1.98412698412698412698e-04)
    p = fma(p, r, 1.38888888888888888889e-03)
    p = fma(p, r, 8.33333333333333333333e-03)
    p = fma(p, r, 4.16666666666666666667e-02)
    p = fma(p, r, 1.66666666666666666667e-01)
    p = fma(p, r, 0.5)
    p = fma(p, r, 1.0)
    p = fma(p, r, 1.0)
    normal = n >= _MIN_NORMAL_EXPONENT
    k = np.int64(n if normal else _MIN_NORMAL_EXPONENT)  # keeps the product normal
    result = p * int_as_float((k + 1023) << 52)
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
