"""Compiled (numba) kernels for the fused finite-horizon pass of ``expected_visitation``.

This module is optional: it imports numba at the top and is itself imported only when
:func:`maxent_grid.expected_visitation` picks ``backend="numba"`` (explicitly, or through
``"auto"`` on a large problem).  ``import maxent_grid`` never imports it.

The recursion is exactly the one of :mod:`maxent_grid.dp` (CONVENTIONS.md, "Soft (softmin)
dynamic programming" and "Forward visitation")::

    Q_t(s, a) = c(s, a) + discount * sum_s' P(s' | s, a) V_{t+1}(s')
    V_t(s)    = softmin_tau Q_t(s, .)          (V_t(g) = c_T(g) at a terminal state g)
    pi_t      = exp(-(Q_t - min_a Q_t) / tau) / sum_a (...)
    D_{t+1}   = P^T (D_t pi_t) + [terminal] D_t

with the conventions of :func:`maxent_grid.softmin._softmin_rows` for ``+inf`` (a row with no
finite entry has value ``+inf`` and a zero policy row) and for ``tau == 0`` (hard minimum,
ties within ``TIE_RTOL * max(1, |min Q|)`` split evenly).

Data layout
-----------
:func:`local_transitions` re-encodes the padded successor lists ``(S, A, K)`` of a
:class:`~maxent_grid.TabularMDP` once per MDP: the distinct successors of each state
(``M <= A K`` "neighbours", 8 on an 8-connected grid with slip) and a *pattern* id naming
one of a few shared tables of transition weights by (action, neighbour) (a grid has a few
dozen patterns).  :func:`make_layout` then renumbers the states inside each block of
``block_size`` consecutive states so that states of one pattern are adjacent, and stores
costs, neighbours, policies and ``rho`` action-major (``[a, s]``).  In a run of states of one
pattern the weights are loop constants, so ``Q = c + discount P V`` is a handful of vector
multiply-adds per non-zero weight, and the transitions stream ``4 M + 4`` bytes per state
instead of ``12 A K``.

Kernels
-------
:func:`soft_backup` is the fused Bellman backup (gather, ``Q``, row minimum, exp-sum, ``V``,
optionally ``pi_t`` as float64 or float32).  :func:`forward_step` reads a stored ``pi_t`` or
recomputes it from ``V_{t+1}``, and scatters ``D_t pi_t P`` into ``D_{t+1}``.  The scatter
is race-free without atomics: the states are cut into contiguous chunks and, when the
successors of a chunk stay within its neighbour chunks (true for row-major grids whose
chunks span more than two rows; the automatic layout takes fewer, wider chunks on a wide
grid to keep it so), even and odd chunks run in two parallel phases; otherwise each chunk
scatters into a private buffer, summed afterwards in chunk order.  The chunks and blocks
depend on the problem's size only (:data:`LAYOUT_THREADS`), so the results are the same
bits on any number of threads.  Blocks that hold no probability mass are skipped.
Exponentials and logarithms are vectorisable polynomial evaluations accurate to about one
ulp (libm's calls do not vectorise; :mod:`maxent_grid._kernel_math`), with explicit fused
multiply-adds, and exponentials below 3.2e-308 flushed to zero (subnormal arithmetic is
slow, and such terms do not change a softmin).  No kernel has a fast-math flag: ``Q`` is
computed operation for operation as the numpy path does, because the policy magnifies its
rounding by ``1 / tau``.  Even ``contract`` alone is excluded, on the drivers too: numba
compiles a callee that sets no ``fastmath`` of its own with its caller's flags
(``inherit_if_not_set("fastmath")``), so a ``contract`` driver fused the multiply-adds of
``Q`` in the general path and the generated kernels (until session 7: ``Q`` one ulp off
the numpy path, 7e-6 in a policy at temperature 1e-6).  Every fused multiply-add is an
explicit :func:`fma`.

For the common shapes (8 actions and up to 8 neighbours, 4 actions and up to 5:
:func:`fused_kind`), blocks are computed by generated kernels of :mod:`maxent_grid._fused`
instead: the whole backup of a state in one loop, with ``Q`` in registers, which gives the
same bits as the general path in about three quarters of its time (N = 640 and 1000,
8-connected, two threads: 18-27% less per backup).  A pattern whose actions each have at
most ``_fused.SPARSE = 3`` non-zero weights (a grid's slip model: the intended move and
its two neighbours) has a *sparse* kernel, which sums only those (:func:`sparse_weights`;
the dense kernel sums all ``M`` weights per action, most of them zeros that add exact
zeros, so both give the same bits): 8-12% less per backup again at N = 1000, 8-connected
with slip (24 instead of 64 products per state).  The sparse kernels never multiply a
neighbour's value by a zero weight, so they also compute blocks with an infinite
neighbour value; blocks that need the dense kernel there (a zero weight times ``+inf``
would be NaN, :func:`_fused_fits`) and ``tau = 0`` stay on the general path.  The forward
step from a stored float64 policy likewise computes ``rho``, ``total_sa`` and the flow of
a state in one generated loop (17-21% less per step), before the same scatter; its dense
flow is kept (a sparse one, reading ``rho`` back from a buffer, was 10% slower).

Where a block's states of one pattern and their neighbours are both runs of consecutive
states (the interior cells of a row of a grid, :data:`DIRECT_MIN` of them or more: the
layout's *direct* groups), no neighbour index is read: the fixed kernels' direct variants
load ``V_{t+1}`` at ``neighbours_t[m, start] + j`` without the gather, and the scatter adds
each neighbour's flow to a contiguous slice, in the same order (the same bits).  On an open
1000 x 1000 map that takes backups from 7.9 to 6.4 ms plain and from 8.9 to 6.9 ms with
the policy, and a whole pass 14% less; the benchmark's walled random map has few such
runs and keeps its speed.

Small problems: one call
------------------------
Below ``SINGLE_CALL_MAX_WORK`` state-action-steps (and unless a layout or storage option
is given), :func:`single_call_pass` runs the whole pass in one compiled call on one thread:
the backward pass stores every ``pi_t`` (at most 64 MiB), the forward pass reads them.  It
works on the numpy path's own sparse operators, re-laid action-major and padded to a fixed
row width (:func:`_single_call_operators`), so ``Q`` and ``D_{t+1}`` are summed in the
numpy path's order, and it shares :func:`_softmin_block`, so ``V_0`` is the blocked
pass's to the bit.  On the benchmark's 10 x 10 to 80 x 80 grids it takes 0.1-29 ms per
gradient evaluation against 0.7-52 ms for the blocked pass, whose Python loop launches
parallel kernels at every step.

Checkpointing
-------------
:func:`plan_segments` chooses the segment length ``k`` from ``VALUE_MEMORY_BUDGET_BYTES``.
The backward pass stores ``V_t`` at the multiples of ``k`` and, for the first segment, what
the forward pass needs (its values, or its policies).  Each later segment is recomputed
once from its checkpoint, only on the blocks that the initial distribution can have reached
by then (a breadth-first bound), keeping either its values (the forward step then
recomputes ``Q`` and the exponentials) or its policies (the forward step only reads them).
By default the values are kept when every ``V_t`` fits the memory budget (then nothing is
recomputed), the policies otherwise.  When some terminal costs are ``+inf`` (a goal that
must be reached), a block whose states all need more than ``H - t`` steps to reach a
finite terminal cost (a breadth-first distance, :func:`steps_to_finite`) has
``V_t = +inf`` and is filled rather than computed, in both backward passes.  Policies are
kept as float64: float32 ones (rows renormalised on reading) drift from the float64 result
by 2e-7 at horizon 160 and 1.1e-6 at horizon 640 on 8-connected grids, past the 1e-6 that
would make them acceptable.

Values for other passes
-----------------------
Sampling and the anomaly scores read only a few rows of each ``Q_t`` and ``pi_t`` (at the
paths' states).  :func:`backward_values` yields every ``V_t`` backward and
:func:`forward_values` forward in time (checkpointed as above), both from the same backups,
in the original state numbering; the caller computes the rows it reads from ``V_{t+1}``
with the numpy backup's arithmetic (:func:`maxent_grid.dp._backup_rows`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from dataclasses import dataclass

# Idle OpenMP workers spin briefly (GOMP_SPINCOUNT=1000, a few microseconds), then sleep,
# unless the user chose a wait policy.  The kernels run thousands of short parallel loops:
# libgomp's default (spin for about 300000 iterations) lets spinning workers starve the
# working ones when the cores are shared (several times slower under load), while
# OMP_WAIT_POLICY=PASSIVE (never spin) pays a wake-up of about 100 us per loop on this
# machine (a 32 x 32 pass: 27 ms against 2.6 ms; 200 x 200: 0.44 s against 0.30 s; with
# one core busy elsewhere, 0.60 s against 0.69 s).
if "OMP_WAIT_POLICY" not in os.environ:
    os.environ.setdefault("GOMP_SPINCOUNT", "1000")

import numba
import numpy as np
from numba import njit, prange

from . import _fused
from ._kernel_math import (
    EXACT_JIT,
    exp_nonpositive,
    fma,
    load_input,
    softmin_value,
    store_output,
    tagged_access,
)
from ._validation import check_memory
from .dp import LOST_MASS_TOLERANCE, _check_lost_mass
from .mdp import TabularMDP
from .softmin import TIE_RTOL

__all__ = [
    "LocalTransitions",
    "Layout",
    "local_transitions",
    "make_layout",
    "plan_segments",
    "soft_backup",
    "forward_step",
    "expected_visitation",
    "backward_values",
    "forward_values",
    "count_moments",
    "streamed_bytes",
    "VALUE_MEMORY_BUDGET_BYTES",
]

#: Memory the checkpointed pass may spend on stored value vectors and policies.
VALUE_MEMORY_BUDGET_BYTES = 1536 * 2**20
#: Largest number of states per block (the unit of work, of vectorisation and of
#: mass/reach skipping); smaller problems get smaller blocks, see :func:`auto_block_size`.
BLOCK_SIZE = 4096
#: Smallest automatic block size.
MIN_BLOCK_SIZE = 256
#: Runs of one pattern shorter than this are computed state by state, not vectorised.
SMALL_GROUP = 16
#: Shortest *direct* run (:class:`Layout`): consecutive states of one pattern whose
#: neighbours are consecutive too, so that kernels address them without an index.  Each
#: direct run splits a group in up to three, and short runs cost more in loop set-up and
#: scalar remainders than their index reads: with 16 the benchmark's walled 1000 x 1000
#: map had 28% of its states in direct runs and backups 35% slower; with 64 it has almost
#: none and the same speed, while an open map keeps its rows (backups 19-23% faster).
DIRECT_MIN = 64
#: Chunks per thread in the parallel schedule (each a contiguous range of blocks).
CHUNKS_PER_THREAD = 8
#: The thread count the layout's blocks and chunks are sized for, whatever the number of
#: threads numba runs: the chunks fix the order in which the forward pass adds arrivals
#: into ``D_{t+1}``, so a layout sized by the machine's thread count gave results that
#: differed in the last bits (about 1e-15) from one thread count to another.  With a fixed
#: layout the bits are the same on 1, 2 or 16 threads; the threads share its chunks, from
#: ``CHUNKS_PER_THREAD * LAYOUT_THREADS`` (16) on small problems up to ``MAX_CHUNKS`` on
#: large ones (:func:`auto_chunks`).  Machines with many more threads than 2 may balance a
#: mid-sized problem (16-32 chunks) less well than a layout of their own would; this
#: 2-core machine cannot measure it.
LAYOUT_THREADS = 2
#: The most chunks a layout has: large problems get up to this many (two blocks each at
#: least), so that machines with more threads than ``LAYOUT_THREADS`` share them finely.
MAX_CHUNKS = 64
#: The :class:`Layout` arrays ``group_<name>`` that the kernels take, in their order.
GROUP_FIELDS = ("ptr", "pattern", "start", "stop", "direct")
#: First-arrival time of a state the initial distribution never reaches.
UNREACHED = np.iinfo(np.int64).max

#: Counters of the latest :func:`expected_visitation` call (read by the benchmarks and
#: tests; one process-wide dict, not meant for concurrent calls).
LAST_RUN: dict = {}

# No fast-math flag, not even ``contract``: see the module docstring.
_JIT = EXACT_JIT


# ------------------------------------------------------------------ block primitives
# Everything below works in the layout's internal numbering.  A block is the ``n`` states
# ``s0 .. s0 + n - 1``; block buffers are indexed ``[row, j]`` with ``j = s - s0``.  Group ``g``
# of block ``b`` (``group_ptr[b] <= g < group_ptr[b + 1]``) is the run ``group_start[g] <=
# j < group_stop[g]`` of states of pattern ``group_pattern[g]``.  Loops run over views from
# index 0 and index arrays are unsigned, so numba's negative-index handling folds away and
# the loops vectorise.


@njit(inline="always", **_JIT)
def _gather(neighbours_t, v_next, s0, n, workspace, stride):
    """``workspace[m * stride + j] = V_{t+1}(m-th neighbour of s0 + j)``; whether any of
    them is ``+inf``.

    The loads and stores are tagged (:mod:`maxent_grid._kernel_math`) and the infinite
    values counted rather than or-ed into a flag: on its own, 4.9 against 6.2 ns per state
    with plain indexing (one thread, N = 1000); within the noise in a whole backup.
    """
    n_infinite = 0
    for m in range(neighbours_t.shape[0]):
        idx = neighbours_t[m, s0 : s0 + n]
        row = m * stride
        for j in range(n):
            value = load_input(v_next, idx[j])
            store_output(workspace, row + j, value)
            n_infinite += value == np.inf
    return n_infinite > 0


@njit(inline="always", **_JIT)
def _has_direct(group_ptr, group_pattern, group_direct, fixed, b):
    """Whether block ``b`` has a group that the direct kernels compute (direct, and of a
    ``fixed`` pattern, :func:`fused_tables`), whose gather :func:`_gather_groups` skips."""
    for g in range(group_ptr[b], group_ptr[b + 1]):
        if group_direct[g] and fixed[group_pattern[g]]:
            return True
    return False


@njit(inline="always", **_JIT)
def _gather_groups(
    neighbours_t, v_next, group_ptr, group_pattern, group_start, group_stop, group_direct,
    fixed, b, s0, workspace, stride,
):  # fmt: skip
    """:func:`_gather` of the groups of block ``b`` that the direct kernels do not compute
    (see :func:`_has_direct`); whether any value gathered is ``+inf``.  Consecutive groups
    to gather are gathered as one range."""
    g_end = group_ptr[b + 1]
    n_infinite = 0
    for m in range(neighbours_t.shape[0]):
        row = m * stride
        g = group_ptr[b]
        while g < g_end:
            if group_direct[g] and fixed[group_pattern[g]]:
                g += 1
                continue
            j0 = group_start[g]
            while g < g_end and not (group_direct[g] and fixed[group_pattern[g]]):
                g += 1
            idx = neighbours_t[m, s0 + j0 : s0 + group_stop[g - 1]]
            for j in range(idx.size):
                value = load_input(v_next, idx[j])
                store_output(workspace, row + j0 + j, value)
                n_infinite += value == np.inf
    return n_infinite > 0


@njit(**EXACT_JIT)  # no fast-math at all: see below
def _q_block(
    cost_t, group_ptr, group_pattern, group_start, group_stop,
    nz_ptr, nz_neighbour, nz_action, nz_weight, discount, b, s0, n, vl, q,
):  # fmt: skip
    """``q[a, j] = c(s, a) + discount * sum_m P(m | s, a) V_{t+1}(m)`` for ``s = s0 + j``,
    from the neighbour values ``vl`` (:func:`_gather`).

    Only the non-zero probabilities are used, so ``+inf`` values never meet a zero weight;
    terminal states (pattern 0) get ``+inf``.  The arithmetic is that of the numpy path,
    operation for operation (a CSR product summing over the successors in increasing
    order from 0, then ``* discount + c``, no fused multiply-adds): at small temperatures
    the policy magnifies rounding differences in ``Q`` by ``1 / tau``.
    """
    n_actions = cost_t.shape[0]
    for g in range(group_ptr[b], group_ptr[b + 1]):
        p = group_pattern[g]
        j0 = group_start[g]
        width = group_stop[g] - j0
        fill = np.inf if p == 0 else 0.0
        if width < SMALL_GROUP:  # state by state: no per-weight loop set-up
            for j in range(j0, j0 + width):
                for a in range(n_actions):
                    q[a, j] = fill
                for z in range(nz_ptr[p], nz_ptr[p + 1]):
                    q[nz_action[z], j] += nz_weight[z] * vl[nz_neighbour[z], j]
            continue
        for a in range(n_actions):
            qa = q[a, j0 : j0 + width]
            for j in range(width):
                qa[j] = fill
        for z in range(nz_ptr[p], nz_ptr[p + 1]):
            w = nz_weight[z]
            qa = q[nz_action[z], j0 : j0 + width]
            vm = vl[nz_neighbour[z], j0 : j0 + width]
            for j in range(width):
                qa[j] += w * vm[j]
    for a in range(n_actions):
        qa = q[a, :n]
        ca = cost_t[a, s0 : s0 + n]
        for j in range(n):
            qa[j] = qa[j] * discount + ca[j]


@njit(**EXACT_JIT)
def _softmin_block(q, n, temperature, row_min, shift, total, values, normalise):
    """Values of a block, and its unnormalised policy weights in place of ``q``.

    With ``normalise`` the weights become the policy.  Mirrors ``softmin._softmin_rows``:
    ``values[j] = +inf`` and a zero policy row when the row has no finite entry;
    ``temperature == 0`` takes the hard minimum with ties split evenly.  The arithmetic is
    that of the generated kernels of :mod:`maxent_grid._fused`, bit for bit.
    """
    n_actions = q.shape[0]
    q0 = q[0, :n]
    for j in range(n):
        row_min[j] = q0[j]
    for a in range(1, n_actions):
        qa = q[a, :n]
        for j in range(n):
            row_min[j] = qa[j] if qa[j] < row_min[j] else row_min[j]
    for j in range(n):
        shift[j] = row_min[j] if row_min[j] < np.inf else 0.0
        total[j] = 0.0
    if temperature == 0.0:
        for j in range(n):  # the tie tolerance, kept in values[] until the values are set
            values[j] = TIE_RTOL * max(1.0, abs(shift[j])) if row_min[j] < np.inf else -np.inf
        for a in range(n_actions):
            qa = q[a, :n]
            for j in range(n):
                w = 1.0 if qa[j] - shift[j] <= values[j] else 0.0
                total[j] += w
                qa[j] = w
        for j in range(n):
            values[j] = row_min[j]
    else:
        scale = -1.0 / temperature
        for a in range(n_actions):
            qa = q[a, :n]
            for j in range(n):
                w = exp_nonpositive((qa[j] - shift[j]) * scale)
                total[j] += w
                qa[j] = w
        for j in range(n):
            values[j] = softmin_value(shift[j], temperature, total[j])
    if normalise:
        for j in range(n):
            total[j] = 1.0 / total[j] if total[j] > 0.0 else 1.0
        for a in range(n_actions):
            qa = q[a, :n]
            for j in range(n):
                qa[j] = qa[j] * total[j]


@njit(inline="always", **_JIT)
def _workspace_stride(block_size):
    """Row stride of a block's neighbour-value workspace: the generated kernels' constant
    ``STRIDE`` (they need it), or the block size when blocks are larger (no fused kernel)."""
    return max(_fused.STRIDE, block_size)


@njit(inline="always", **_JIT)
def _workspace(n_neighbours, fused_kind, tables, stride):
    """The flat neighbour-value workspace of a block, rows ``stride`` apart.

    Rows ``0 .. n_neighbours - 1`` are written by :func:`_gather` before use.  With a
    generated kernel (``fused_kind != 0``) there are ``M + 1`` rows at least, ``M`` the
    kernel's neighbours (``tables[0].shape[1]``): the rows from ``n_neighbours`` to ``M``
    are zeros, those a dense kernel reads with zero weights and the row ``M`` on which the
    sparse kernels' padding sits (:func:`sparse_weights`).
    """
    n_rows = n_neighbours if fused_kind == 0 else max(n_neighbours, tables[0].shape[1] + 1)
    workspace = np.empty(n_rows * stride)
    workspace[n_neighbours * stride :] = 0.0
    return workspace


@njit(**_JIT)
def _fused_fits(tables, group_ptr, group_pattern, b, infinite):
    """Whether the generated kernels may compute block ``b``: always when its neighbour
    values are finite, otherwise only when every run of it has a sparse kernel (the dense
    ones multiply every neighbour's value, some by zero weights)."""
    if not infinite:
        return True
    slot = tables[1]
    for g in range(group_ptr[b], group_ptr[b + 1]):
        p = group_pattern[g]
        if p != 0 and slot[p, 0, 0] < 0:  # (terminal states, pattern 0, compute nothing)
            return False
    return True


@njit(**EXACT_JIT)
def _fused_block(
    kind, tables, cost_t, group_ptr, group_pattern, group_start, group_stop, group_direct,
    neighbours_t, v_next, terminal_cost, discount, temperature, b, s0, workspace, v_out,
    out_lo, policy, pol_lo, want_policy,
):  # fmt: skip
    """``V_t`` (and with ``want_policy`` ``pi_t``) of block ``b`` by the generated kernels
    of shape ``kind``, run by run: a direct run of the fixed slot table by the direct kernel,
    from ``V_{t+1}`` (``v_next``) itself; any other from the neighbour values in
    ``workspace`` (:func:`_gather_groups`), by the fixed or sparse kernel of its pattern if
    it has one, else by the dense one (which needs finite values: :func:`_fused_fits`).
    ``tables`` is :func:`fused_tables`.

    Entry ``j`` of the block goes to ``v_out[out_lo + j]`` and ``policy[:, pol_lo + j]``;
    terminal states (pattern 0) get their terminal cost and a zero policy row.  Returns the
    number of states the direct kernels computed.
    """
    scale = -1.0 / temperature
    dense, slot, weight, fixed = tables
    n_direct = 0
    for g in range(group_ptr[b], group_ptr[b + 1]):
        p = group_pattern[g]
        j0 = group_start[g]
        width = group_stop[g] - j0
        if p == 0:
            for j in range(j0, j0 + width):
                v_out[out_lo + j] = terminal_cost[s0 + j]
                if want_policy:
                    for a in range(policy.shape[0]):
                        policy[a, pol_lo + j] = 0.0
            continue
        if group_direct[g] and fixed[p]:
            _fused.run_direct(
                kind, want_policy, weight[p], cost_t, v_next, neighbours_t, s0 + j0, width,
                discount, scale, temperature, v_out, out_lo + j0, policy, pol_lo + j0,
            )  # fmt: skip
            n_direct += width
            continue
        _fused.run(
            kind, want_policy, dense[p], slot[p], weight[p], fixed[p], cost_t, workspace,
            s0 + j0, j0, width, discount, scale, temperature, v_out, out_lo + j0, policy,
            pol_lo + j0,
        )  # fmt: skip
    return n_direct


@njit(**EXACT_JIT)
def _fused_flow(
    kind, tables, group_ptr, group_pattern, group_start, group_stop, b, s0, policy, p_base,
    mass, total_sa_t, step_weight, workspace, total,
):  # fmt: skip
    """``rho = mass * pi``, ``total_sa += step_weight * rho``, the row sums of ``pi`` (into
    ``total``) and the flow to each neighbour (into the workspace rows) of block ``b``,
    run by run, by the generated forward kernel ``kind``.  ``pi`` of entry ``j`` of the
    block is ``policy[:, p_base + j]`` (``p_base = s0`` for a stored policy, 0 for the
    block's own buffer)."""
    dense = tables[0]
    for g in range(group_ptr[b], group_ptr[b + 1]):
        j0 = group_start[g]
        _fused.run_forward(
            kind, dense[group_pattern[g]], policy, p_base + j0, mass, total_sa_t, step_weight,
            s0 + j0, j0, group_stop[g] - j0, workspace, total,
        )  # fmt: skip


# ------------------------------------------------------------------------- kernels
@njit(parallel=True, **_JIT)
def soft_backup(
    cost_t, neighbours_t, pattern, group_ptr, group_pattern, group_start, group_stop,
    group_direct, nz_ptr, nz_neighbour, nz_action, nz_weight, terminal_cost, discount, temperature,
    v_next, v_out, chunk_lo, chunk_hi, chunk_order, block_size, first_arrival, last_live,
    t_now, policy_out, want_policy, fused_kind, tables,
):  # fmt: skip
    """One soft Bellman backup ``V_t = softmin(c + discount P V_{t+1})`` into ``v_out``.

    Arguments are in a :class:`Layout`'s internal numbering (``cost_t`` is ``(A, S)``).
    Blocks whose ``first_arrival`` exceeds ``t_now`` are skipped (their entries are left
    as they were).  Blocks whose ``last_live`` is below ``t_now`` hold no state that can
    reach a finite terminal cost in the remaining ``H - t_now`` steps: they get
    ``V_t = +inf`` (and a zero policy) without computing.  Terminal states get
    ``terminal_cost``.  With ``want_policy``, ``policy_out`` ``(A, S)`` (float64, or
    float32 rounded on store) receives ``pi_t`` (zeros at terminal states and at states
    with no allowed action); otherwise it is not touched (pass any array of that type).
    The chunks are visited in ``chunk_order`` (the static split of the parallel loop gives
    each thread a contiguous part of it).  A ``fused_kind`` other than 0 (see
    :func:`fused_kind`) names the generated kernels of :mod:`maxent_grid._fused` that
    compute the blocks they fit (:func:`_fused_fits`), from ``tables`` (the layout's
    transition weights, :func:`fused_tables`); they give the same bits as the general
    path.  The direct groups of the layout (:class:`Layout`) they compute read
    ``V_{t+1}`` without the neighbour indices; the other states' neighbour values are
    gathered first (:func:`_gather_groups`).
    Returns the number of states computed and the number of them that read no neighbour
    index.
    """
    n_actions = cost_t.shape[0]
    n_nb = neighbours_t.shape[0]
    stride = _workspace_stride(block_size)
    done = np.zeros(chunk_lo.size, dtype=np.int64)
    direct = np.zeros(chunk_lo.size, dtype=np.int64)
    fixed = tables[3]
    for i in prange(chunk_order.size):
        c = chunk_order[i]
        q = np.empty((n_actions, block_size))
        workspace = _workspace(n_nb, fused_kind, tables, stride)
        vl = workspace[: n_nb * stride].reshape((n_nb, stride))
        row_min = np.empty(block_size)
        shift = np.empty(block_size)
        total = np.empty(block_size)
        values = np.empty(block_size)
        for s0 in range(chunk_lo[c], chunk_hi[c], block_size):
            b = s0 // block_size
            if first_arrival[b] > t_now:
                continue
            n = min(block_size, chunk_hi[c] - s0)
            if last_live[b] < t_now:  # no finite value: V = +inf, pi = 0
                v_out[s0 : s0 + n] = np.inf
                if want_policy:
                    policy_out[:, s0 : s0 + n] = 0.0
                continue
            done[c] += n
            partial = fused_kind != 0 and _has_direct(group_ptr, group_pattern, group_direct,
                                                      fixed, b)  # fmt: skip
            if partial:
                infinite = _gather_groups(neighbours_t, v_next, group_ptr, group_pattern,
                                          group_start, group_stop, group_direct, fixed, b, s0,
                                          workspace, stride)  # fmt: skip
            else:
                infinite = _gather(neighbours_t, v_next, s0, n, workspace, stride)
            if fused_kind != 0 and _fused_fits(tables, group_ptr, group_pattern, b, infinite):
                direct[c] += _fused_block(
                    fused_kind, tables, cost_t, group_ptr, group_pattern, group_start,
                    group_stop, group_direct, neighbours_t, v_next, terminal_cost, discount,
                    temperature, b, s0, workspace, v_out, s0, policy_out, s0, want_policy,
                )  # fmt: skip
                continue
            if partial:  # the general path reads every neighbour value
                _gather(neighbours_t, v_next, s0, n, workspace, stride)
            _q_block(cost_t, group_ptr, group_pattern, group_start, group_stop, nz_ptr,
                     nz_neighbour, nz_action, nz_weight, discount, b, s0, n, vl, q)  # fmt: skip
            _softmin_block(q, n, temperature, row_min, shift, total, values, want_policy)
            v_b = v_out[s0 : s0 + n]
            pattern_b = pattern[s0 : s0 + n]
            term_b = terminal_cost[s0 : s0 + n]
            for j in range(n):
                v_b[j] = term_b[j] if pattern_b[j] == 0 else values[j]
            if want_policy:
                for a in range(n_actions):
                    qa = q[a, :n]
                    pa = policy_out[a, s0 : s0 + n]
                    for j in range(n):
                        pa[j] = qa[j]
    return done.sum(), direct.sum()


@njit(**_JIT)
def _take_mass(arrive_prev, pattern, total_s, zero_next, step_weight, s0, n, mass):
    """Visits and next-buffer zeroing of a block; ``mass`` gets ``D_t`` (0 at terminals).

    Returns the block's live mass.
    """
    arrive_b = arrive_prev[s0 : s0 + n]
    total_b = total_s[s0 : s0 + n]
    zero_b = zero_next[s0 : s0 + n]
    pattern_b = pattern[s0 : s0 + n]
    live = 0.0
    for j in range(n):
        arrived = arrive_b[j]
        total_b[j] += step_weight * arrived
        zero_b[j] = 0.0
        d = arrived if pattern_b[j] != 0 else 0.0
        mass[j] = d
        live += d
    return live


@njit(**EXACT_JIT)
def _rho_block(mass, s0, n, q, total_sa_t, step_weight):
    """``q = rho = mass * pi`` (``pi`` in ``q``) and ``total_sa += step_weight * rho``."""
    for a in range(q.shape[0]):
        qa = q[a, :n]
        ta = total_sa_t[a, s0 : s0 + n]
        for j in range(n):
            qa[j] = mass[j] * qa[j]
            ta[j] = fma(step_weight, qa[j], ta[j])


@njit(**EXACT_JIT)
def _rho_stored(policy, mass, s0, n, q, total, total_sa_t, step_weight):
    """``q = rho = mass * pi`` from a stored float64 policy, in one pass (its rows were
    normalised when stored); ``total`` gets the row sums and ``total_sa += step_weight *
    rho``."""
    for j in range(n):
        total[j] = 0.0
    for a in range(q.shape[0]):
        qa = q[a, :n]
        pa = policy[a, s0 : s0 + n]
        ta = total_sa_t[a, s0 : s0 + n]
        for j in range(n):
            p = pa[j]
            total[j] += p
            r = mass[j] * p
            qa[j] = r
            ta[j] = fma(step_weight, r, ta[j])


@njit(**EXACT_JIT)
def _push_block(
    neighbours_t, group_ptr, group_pattern, group_start, group_stop, group_direct, nz_ptr,
    nz_neighbour, nz_action, nz_weight, b, s0, n, q, flow, out,
):  # fmt: skip
    """The arrivals ``P^T rho`` of a block into ``out`` (``rho = D_t pi_t`` in ``q``); the
    number of states scattered without reading their neighbour indices (:func:`_scatter`).

    Entries of states without mass are scattered too (their ``rho`` is 0): a branch per
    state costs more than the zeros it skips.
    """
    n_nb = neighbours_t.shape[0]
    for g in range(group_ptr[b], group_ptr[b + 1]):
        p = group_pattern[g]
        j0 = group_start[g]
        width = group_stop[g] - j0
        if width < SMALL_GROUP:  # state by state: no per-weight loop set-up
            for j in range(j0, j0 + width):
                for m in range(n_nb):
                    flow[m, j] = 0.0
                for z in range(nz_ptr[p], nz_ptr[p + 1]):
                    m = nz_neighbour[z]
                    flow[m, j] = fma(nz_weight[z], q[nz_action[z], j], flow[m, j])
            continue
        for m in range(n_nb):
            fm = flow[m, j0 : j0 + width]
            for j in range(width):
                fm[j] = 0.0
        for z in range(nz_ptr[p], nz_ptr[p + 1]):
            w = nz_weight[z]
            fm = flow[nz_neighbour[z], j0 : j0 + width]
            qa = q[nz_action[z], j0 : j0 + width]
            for j in range(width):
                fm[j] = fma(w, qa[j], fm[j])
    return _scatter(neighbours_t, group_ptr, group_start, group_stop, group_direct, b, s0,
                    flow, out)  # fmt: skip


@njit(inline="always", **_JIT)
def _scatter(neighbours_t, group_ptr, group_start, group_stop, group_direct, b, s0, flow, out):
    """``out[m-th neighbour of s0 + j] += flow[m, j]``: the arrivals of block ``b``; the
    number of its states (those of direct groups, :class:`Layout`) whose neighbours were
    addressed without reading an index.

    The additions run in the same order whatever the groups (neighbour by neighbour, then
    state by state), so the bits do not depend on which groups are direct.
    """
    n_direct = 0
    g_end = group_ptr[b + 1]
    for m in range(neighbours_t.shape[0]):
        g = group_ptr[b]
        while g < g_end:
            j0 = group_start[g]
            if group_direct[g]:
                fm = flow[m, j0 : group_stop[g]]
                base = np.int64(neighbours_t[m, s0 + j0])
                target = out[base : base + fm.size]
                for j in range(fm.size):
                    target[j] += fm[j]
                g += 1
                continue
            while g < g_end and not group_direct[g]:  # consecutive ones as one range
                g += 1
            fm = flow[m, j0 : group_stop[g - 1]]
            idx = neighbours_t[m, s0 + j0 : s0 + group_stop[g - 1]]
            for j in range(fm.size):
                out[idx[j]] += fm[j]
    for g in range(group_ptr[b], g_end):
        n_direct += (group_stop[g] - group_start[g]) if group_direct[g] else 0
    return n_direct


@njit(parallel=True, **_JIT)
def forward_step(
    cost_t, neighbours_t, pattern, group_ptr, group_pattern, group_start, group_stop,
    group_direct, nz_ptr, nz_neighbour, nz_action, nz_weight, discount, temperature, v_next, policy,
    stored, renormalise, arrive_prev, scatter_out, zero_next, total_sa_t, total_s, step_weight,
    chunk_lo, chunk_hi, chunk_buffer, phase_ptr, phase_chunks, block_size, fused_kind, tables,
):  # fmt: skip
    """One forward step ``t``: ``rho_t = D_t pi_t`` and the arrivals ``P^T rho_t``.

    With ``stored``, ``pi_t`` is read from ``policy`` ``(A, S)`` (float64, or float32 with
    ``renormalise``: rows renormalised); otherwise it is recomputed from ``V_{t+1}`` (``v_next``).
    ``arrive_prev`` is the mass that arrived at time ``t`` (``D_t`` at non-terminal states;
    terminal states take no action, so their mass needs no further tracking).
    ``P^T rho_t`` is added into ``scatter_out[chunk_buffer[c]]`` (zero beforehand),
    ``zero_next`` is zeroed (the scatter buffer of step ``t + 1``),
    ``total_sa_t += step_weight * rho_t`` (``(A, S)``) and
    ``total_s += step_weight * arrive_prev``.  Only blocks holding mass are computed.
    Chunks run phase by phase (``phase_ptr`` into ``phase_chunks``); chunks of one phase
    must not scatter into the same entries.

    ``fused_kind`` and ``tables`` choose the generated kernels that recompute the policy,
    as in :func:`soft_backup`.

    Returns the mass that sat on non-terminal states with no allowed action, the number
    of states whose policy was used (those of blocks holding mass) and the number of them
    that read no neighbour index (direct groups, :class:`Layout`: scattered by offset, and
    when the policy is recomputed, by the direct kernels).
    """
    n_actions = cost_t.shape[0]
    n_nb = neighbours_t.shape[0]
    stride = _workspace_stride(block_size)
    lost = np.zeros(chunk_lo.size)
    done = np.zeros(chunk_lo.size, dtype=np.int64)
    direct = np.zeros(chunk_lo.size, dtype=np.int64)
    fixed = tables[3]
    for ph in range(phase_ptr.size - 1):
        for i in prange(phase_ptr[ph], phase_ptr[ph + 1]):
            c = phase_chunks[i]
            out = scatter_out[chunk_buffer[c]]
            q = np.empty((n_actions, block_size))
            workspace = _workspace(n_nb, fused_kind, tables, stride)
            vl = workspace[: n_nb * stride].reshape((n_nb, stride))
            row_min = np.empty(block_size)
            shift = np.empty(block_size)
            total = np.empty(block_size)
            values = np.empty(block_size)
            mass = np.empty(block_size)
            lost_c = 0.0
            for s0 in range(chunk_lo[c], chunk_hi[c], block_size):
                b = s0 // block_size
                n = min(block_size, chunk_hi[c] - s0)
                fits = False
                recomputed = 0
                live = _take_mass(arrive_prev, pattern, total_s, zero_next, step_weight, s0, n,
                                  mass)  # fmt: skip
                if live == 0.0:
                    continue
                done[c] += n
                if stored and renormalise:
                    _load_policy(policy, s0, n, q, total)
                    _rho_block(mass, s0, n, q, total_sa_t, step_weight)
                elif stored and fused_kind != 0:  # rho, total_sa and the flow in one loop
                    _fused_flow(fused_kind, tables, group_ptr, group_pattern, group_start,
                                group_stop, b, s0, policy, s0, mass, total_sa_t, step_weight,
                                workspace, total)  # fmt: skip
                elif stored:
                    _rho_stored(policy, mass, s0, n, q, total, total_sa_t, step_weight)
                if stored:
                    for j in range(n):
                        if mass[j] != 0.0 and total[j] == 0.0:  # a zero policy row
                            lost_c += mass[j]
                else:
                    partial = fused_kind != 0 and _has_direct(group_ptr, group_pattern,
                                                              group_direct, fixed, b)  # fmt: skip
                    if partial:
                        infinite = _gather_groups(neighbours_t, v_next, group_ptr,
                                                  group_pattern, group_start, group_stop,
                                                  group_direct, fixed, b, s0, workspace,
                                                  stride)  # fmt: skip
                    else:
                        infinite = _gather(neighbours_t, v_next, s0, n, workspace, stride)
                    if fused_kind != 0:
                        fits = _fused_fits(tables, group_ptr, group_pattern, b, infinite)
                    if fits:
                        # (V_{t+1} at a terminal state is its terminal cost)
                        recomputed = _fused_block(
                            fused_kind, tables, cost_t, group_ptr, group_pattern, group_start,
                            group_stop, group_direct, neighbours_t, v_next, v_next, discount,
                            temperature, b, s0, workspace, values, 0, q, 0, True,
                        )  # fmt: skip
                    else:
                        if partial:  # the general path reads every neighbour value
                            _gather(neighbours_t, v_next, s0, n, workspace, stride)
                        _q_block(cost_t, group_ptr, group_pattern, group_start, group_stop,
                                 nz_ptr, nz_neighbour, nz_action, nz_weight, discount, b, s0,
                                 n, vl, q)  # fmt: skip
                        _softmin_block(q, n, temperature, row_min, shift, total, values, True)
                    for j in range(n):
                        if mass[j] != 0.0 and not values[j] < np.inf:  # a zero policy row
                            lost_c += mass[j]
                    if fused_kind != 0:  # the policy is in q; the flow goes to the workspace
                        _fused_flow(fused_kind, tables, group_ptr, group_pattern, group_start,
                                    group_stop, b, s0, q, 0, mass, total_sa_t, step_weight,
                                    workspace, total)  # fmt: skip
                    else:
                        _rho_block(mass, s0, n, q, total_sa_t, step_weight)
                if fused_kind != 0 and not renormalise:  # the flow is in the workspace
                    scattered = _scatter(neighbours_t, group_ptr, group_start, group_stop,
                                         group_direct, b, s0, vl, out)  # fmt: skip
                else:
                    scattered = _push_block(neighbours_t, group_ptr, group_pattern,
                                            group_start, group_stop, group_direct, nz_ptr,
                                            nz_neighbour, nz_action, nz_weight, b, s0, n, q,
                                            vl, out)  # fmt: skip
                # stored: the scatter reads the only indices; recomputed: so does the gather
                direct[c] += scattered if stored else recomputed
            lost[c] = lost_c
    return lost.sum(), done.sum(), direct.sum()


@njit(**_JIT)
def _load_policy(policy, s0, n, q, total):
    """``q = pi_t`` of a block from a stored policy, rows renormalised (float32 rows do
    not sum to 1 exactly; float64 rows change by a factor 1 +- ulp); ``total`` gets the
    inverse row sums, 0 for a zero row."""
    n_actions = q.shape[0]
    for j in range(n):
        total[j] = 0.0
    for a in range(n_actions):
        qa = q[a, :n]
        pa = policy[a, s0 : s0 + n]
        for j in range(n):
            qa[j] = pa[j]
            total[j] += qa[j]
    for j in range(n):
        total[j] = 1.0 / total[j] if total[j] > 0.0 else 0.0
    for a in range(n_actions):
        qa = q[a, :n]
        for j in range(n):
            qa[j] = qa[j] * total[j]


@njit(parallel=True, **_JIT)
def reduce_buffers(buffers, out):
    """``out = buffers.sum(axis=0)`` and zero ``buffers`` (private-buffer scatter)."""
    n_buf, n_states = buffers.shape
    for s in prange(n_states):
        acc = 0.0
        for b in range(n_buf):
            acc += buffers[b, s]
            buffers[b, s] = 0.0
        out[s] = acc


@njit(**_JIT)
def first_arrival_times(neighbours_t, pattern, initial):
    """Breadth-first distance (in steps) from the support of ``initial``; ``UNREACHED``
    where no path leads.  Terminal states (pattern 0) are not expanded."""
    n_nb, n_states = neighbours_t.shape
    dist = np.full(n_states, UNREACHED, dtype=np.int64)
    queue = np.empty(n_states, dtype=np.int64)
    head = 0
    tail = 0
    for s in range(n_states):
        if initial[s] > 0.0:
            dist[s] = 0
            queue[tail] = s
            tail += 1
    while head < tail:
        s = queue[head]
        head += 1
        if pattern[s] == 0:
            continue
        for m in range(n_nb):
            r = neighbours_t[m, s]
            if dist[r] == UNREACHED:
                dist[r] = dist[s] + 1
                queue[tail] = r
                tail += 1
    return dist


@njit(**_JIT)
def steps_to_finite(neighbours_t, pattern, finite):
    """Breadth-first distance (in steps) from each state to the set ``finite`` (states
    whose terminal cost is finite), following transitions forwards; ``UNREACHED`` where
    none is reachable.

    ``V_t(s)`` can be finite only if some path reaches ``finite`` within the remaining
    ``H - t`` steps, so ``V_t(s) = +inf`` whenever this distance exceeds ``H - t``
    (a necessary condition: forbidden actions are not excluded).  Terminal states are
    absorbing (no path leaves them).
    """
    n_nb, n_states = neighbours_t.shape
    # Reverse adjacency (predecessors of each state) in CSR form.
    count = np.zeros(n_states + 1, dtype=np.int64)
    for s in range(n_states):
        if pattern[s] == 0:
            continue
        for m in range(n_nb):
            r = neighbours_t[m, s]
            if r != s:
                count[r + 1] += 1
    for s in range(n_states):
        count[s + 1] += count[s]
    fill = count[:-1].copy()
    preds = np.empty(count[-1], dtype=np.int64)
    for s in range(n_states):
        if pattern[s] == 0:
            continue
        for m in range(n_nb):
            r = neighbours_t[m, s]
            if r != s:
                preds[fill[r]] = s
                fill[r] += 1
    dist = np.full(n_states, UNREACHED, dtype=np.int64)
    queue = np.empty(n_states, dtype=np.int64)
    head = 0
    tail = 0
    for s in range(n_states):
        if finite[s]:
            dist[s] = 0
            queue[tail] = s
            tail += 1
    while head < tail:
        r = queue[head]
        head += 1
        for k in range(count[r], count[r + 1]):
            s = preds[k]
            if dist[s] == UNREACHED:
                dist[s] = dist[r] + 1
                queue[tail] = s
                tail += 1
    return dist


# ------------------------------------------------------------- transition re-encoding
@dataclass(frozen=True, eq=False)
class LocalTransitions:
    """The transitions of a :class:`~maxent_grid.TabularMDP` re-encoded for the kernels.

    Attributes
    ----------
    neighbours : ndarray of int32, shape (n_states, n_neighbours)
        Distinct successors of each state (padded with the state itself).
    pattern : ndarray of int32, shape (n_states,)
        Row of ``slot`` / ``weight`` used by each state; 0 for terminal states.
    slot : ndarray of int32, shape (n_patterns, n_actions, n_successors)
        Index into the state's ``neighbours`` of each successor slot; ``n_neighbours`` for
        an empty slot.
    weight : ndarray of float64, shape (n_patterns, n_actions, n_successors)
        Probability of each slot (duplicate successors merged, empty slots 0).
    dense : ndarray of float64, shape (n_patterns, n_neighbours, n_actions)
        The same probabilities by neighbour: ``dense[p, m, a] = P(neighbours[s, m] | s, a)``
        for a state ``s`` of pattern ``p``.
    nz_ptr : ndarray of int64, shape (n_patterns + 1,)
    nz_neighbour, nz_action : ndarray of int32, shape (n_nonzero,)
    nz_weight : ndarray of float64, shape (n_nonzero,)
        The non-zeros of ``dense``, pattern by pattern (``nz_ptr[p] .. nz_ptr[p + 1] - 1``),
        by action and then by increasing neighbour.
    """

    neighbours: np.ndarray
    pattern: np.ndarray
    slot: np.ndarray
    weight: np.ndarray
    dense: np.ndarray
    nz_ptr: np.ndarray
    nz_neighbour: np.ndarray
    nz_action: np.ndarray
    nz_weight: np.ndarray

    @property
    def n_states(self) -> int:
        return int(self.neighbours.shape[0])

    @property
    def nbytes(self) -> int:
        arrays = (self.neighbours, self.pattern, self.slot, self.weight, self.dense, self.nz_weight)
        return sum(a.nbytes for a in arrays)


def _row_hash(local: np.ndarray, prob: np.ndarray) -> np.ndarray:
    """A 64-bit hash of each row of ``(local, prob)`` (FNV-style over 64-bit words)."""
    words = np.concatenate(
        [local.astype(np.int64).view(np.uint64), np.ascontiguousarray(prob).view(np.uint64)],
        axis=1,
    )
    h = np.full(words.shape[0], 0xCBF29CE484222325, dtype=np.uint64)
    prime = np.uint64(0x100000001B3)
    shift = np.uint64(29)
    for j in range(words.shape[1]):
        h ^= words[:, j]
        h *= prime
        h ^= h >> shift
    return h


def local_transitions(mdp: TabularMDP, *, chunk: int = 1 << 16) -> LocalTransitions:
    """Re-encode ``mdp``'s successor lists as :class:`LocalTransitions` (cached on ``mdp``).

    Works through the states ``chunk`` at a time, so the transient memory stays small.
    Identical ``(slot, weight)`` rows share one pattern, found by a 64-bit row hash that is
    then verified exactly (on a collision, every state gets a pattern of its own).
    """
    cached = mdp.__dict__.get("_local_transitions")
    if cached is None and mdp.n_states >= 2**31 - 1:
        raise ValueError(
            f"mdp has {mdp.n_states} states; the compiled kernels index states with 32 bits "
            "(at most 2**31 - 2 states): use backend='numpy'."
        )
    if cached is None:
        cached = _encode(mdp, chunk, share=True)
        if cached is None:  # pragma: no cover - a 64-bit hash collision
            cached = _encode(mdp, chunk, share=False)
        mdp.__dict__["_local_transitions"] = cached
    return cached


def _encode(mdp: TabularMDP, chunk: int, share: bool) -> LocalTransitions | None:
    n_states, n_actions, n_succ = mdp.successors.shape
    width = n_actions * n_succ
    terminal = mdp.terminal
    pattern = np.zeros(n_states, dtype=np.int32)
    pieces = []
    table: dict[int, int] = {}
    reps_local: list[np.ndarray] = [np.full((1, width), -1, dtype=np.int32)]
    reps_prob: list[np.ndarray] = [np.zeros((1, width))]
    n_patterns = 1
    for lo in range(0, n_states, chunk):
        hi = min(n_states, lo + chunk)
        n = hi - lo
        succ = mdp.successors[lo:hi].reshape(n, width)
        prob = mdp.probabilities[lo:hi].reshape(n, width)
        live = ~terminal[lo:hi]
        used = (prob > 0) & live[:, None]
        flat = np.where(used, succ, n_states).astype(np.int64)
        order = np.argsort(flat, axis=1, kind="stable")
        ordered = np.take_along_axis(flat, order, axis=1)
        valid = ordered < n_states
        new = valid.copy()
        new[:, 1:] &= ordered[:, 1:] != ordered[:, :-1]
        rank = np.cumsum(new, axis=1, dtype=np.int32) - 1
        n_nb = max(1, int(new.sum(axis=1).max(initial=0)))
        nbr = np.repeat(np.arange(lo, hi, dtype=np.int32)[:, None], n_nb, axis=1)
        rows, cols = np.nonzero(new)
        nbr[rows, rank[rows, cols]] = ordered[rows, cols]
        pieces.append(nbr)
        local = np.full((n, width), -1, dtype=np.int32)
        np.put_along_axis(local, order, np.where(valid, rank, -1), axis=1)
        local = local.reshape(n, n_actions, n_succ)
        w = np.where(used, prob, 0.0).reshape(n, n_actions, n_succ)
        for k in range(1, n_succ):  # merge duplicate successors of one (s, a)
            for k0 in range(k):
                dup = (local[:, :, k] == local[:, :, k0]) & (local[:, :, k] >= 0)
                w[:, :, k0] += np.where(dup, w[:, :, k], 0.0)
                w[:, :, k] = np.where(dup, 0.0, w[:, :, k])
                local[:, :, k] = np.where(dup, -1, local[:, :, k])
        local = local.reshape(n, width)
        w = w.reshape(n, width)
        if not share:
            ids_of_state = np.where(live, n_patterns + np.arange(n), 0).astype(np.int32)
            reps_local.append(local)
            reps_prob.append(w)
            n_patterns += n
            pattern[lo:hi] = ids_of_state
            continue
        hashes = _row_hash(local, w)
        unique, first, inverse = np.unique(hashes, return_index=True, return_inverse=True)
        ids = np.empty(unique.size, dtype=np.int32)
        fresh = []
        for u, (h, f) in enumerate(zip(unique.tolist(), first.tolist(), strict=True)):
            pid = table.get(h)
            if pid is None:
                pid = table[h] = n_patterns
                n_patterns += 1
                fresh.append(f)
            ids[u] = pid
        if fresh:
            reps_local.append(local[fresh])
            reps_prob.append(w[fresh])
        ids_of_state = ids[inverse.ravel()]
        rep_l = np.concatenate(reps_local)[ids_of_state]
        rep_p = np.concatenate(reps_prob)[ids_of_state]
        same = (rep_l == local).all(axis=1) & (rep_p.view(np.uint64) == w.view(np.uint64)).all(
            axis=1
        )
        if not same[live].all():  # pragma: no cover - a 64-bit hash collision
            return None
        pattern[lo:hi] = np.where(live, ids_of_state, 0)
    n_nb = max(p.shape[1] for p in pieces)
    neighbours = np.empty((n_states, n_nb), dtype=np.int32)
    lo = 0
    for p in pieces:
        hi = lo + p.shape[0]
        neighbours[lo:hi, : p.shape[1]] = p
        neighbours[lo:hi, p.shape[1] :] = np.arange(lo, hi, dtype=np.int32)[:, None]
        lo = hi
    slot = np.concatenate(reps_local).reshape(-1, n_actions, n_succ)
    slot = np.ascontiguousarray(np.where(slot < 0, n_nb, slot), dtype=np.int32)
    weight = np.ascontiguousarray(np.concatenate(reps_prob).reshape(-1, n_actions, n_succ))
    n_patterns = slot.shape[0]
    dense = np.zeros((n_patterns, n_nb + 1, n_actions))
    p_idx, a_idx, _ = np.indices(slot.shape)
    np.add.at(dense, (p_idx, slot, a_idx), weight)  # one slot per (pattern, neighbour, action)
    dense = np.ascontiguousarray(dense[:, :n_nb, :])
    p_nz, a_nz, m_nz = np.nonzero(dense.transpose(0, 2, 1))  # by pattern, action, neighbour
    nz_ptr = np.zeros(n_patterns + 1, dtype=np.int64)
    np.cumsum(np.bincount(p_nz, minlength=n_patterns), out=nz_ptr[1:])
    return LocalTransitions(
        neighbours,
        pattern,
        slot,
        weight,
        dense,
        nz_ptr,
        m_nz.astype(np.int32),
        a_nz.astype(np.int32),
        dense[p_nz, m_nz, a_nz],
    )


# ------------------------------------------------------------------------------ layout
@dataclass(frozen=True, eq=False)
class Layout:
    """Internal state numbering, blocks, chunks and scatter plan of the kernels.

    Internal state ``i`` is original state ``perm[i]`` (``inv`` is the inverse): the states
    of each block of ``block_size`` consecutive states, sorted (stably) by pattern.  The
    arrays below are in the internal numbering.

    A group is a run of states of one pattern in one block.  A *direct* group is also a run
    of neighbours: ``neighbours_t[m, i + 1] == neighbours_t[m, i] + 1`` for every ``m`` and
    consecutive states ``i, i + 1`` in it (at least ``DIRECT_MIN`` of them), so that the
    kernels address neighbour ``m`` of its ``j``-th state as ``neighbours_t[m, start] + j``,
    reading no index.  On an open grid, the interior cells of a row are such runs (their
    neighbours are interior cells of the rows above and below and of their own row, each
    numbered in row order); near walls the neighbours' patterns differ, which the sort by
    pattern numbers apart, and the runs are short.  Groups are split where a direct run
    starts and ends, which changes no result: the kernels compute each state on its own.

    Attributes
    ----------
    neighbours_t : ndarray of uint32, shape (n_neighbours, n_states)
        ``neighbours_t[m, i]``: the ``m``-th neighbour of state ``i``.
    pattern : ndarray of uint32, shape (n_states,)
    group_ptr : ndarray of int64, shape (n_blocks + 1,)
    group_pattern, group_start, group_stop : ndarray of uint32, shape (n_groups,)
        Runs of equal pattern inside each block (positions relative to the block start).
    group_direct : ndarray of bool, shape (n_groups,)
        Whether each group is direct.
    chunk_lo, chunk_hi : ndarray of int64, shape (n_chunks,)
    chunk_order : ndarray of int64, shape (n_chunks,)
        Chunks interleaved by thread (``r, r + T, r + 2T, ...`` for thread ``r`` of ``T``):
        a distribution spreading from one corner then keeps every thread busy.
    chunk_buffer : ndarray of int64, shape (n_chunks,)
        Scatter buffer of each chunk (all 0 when ``colored``).
    phase_ptr, phase_chunks : ndarray of int64
        Chunks of each scatter phase.
    colored : bool
        Whether the two-phase (even/odd chunk) scatter into one buffer is race-free.
    """

    block_size: int
    perm: np.ndarray
    inv: np.ndarray
    neighbours_t: np.ndarray
    pattern: np.ndarray
    group_ptr: np.ndarray
    group_pattern: np.ndarray
    group_start: np.ndarray
    group_stop: np.ndarray
    group_direct: np.ndarray
    chunk_lo: np.ndarray
    chunk_hi: np.ndarray
    chunk_order: np.ndarray
    chunk_buffer: np.ndarray
    phase_ptr: np.ndarray
    phase_chunks: np.ndarray
    colored: bool

    @property
    def n_states(self) -> int:
        return int(self.pattern.size)

    @property
    def n_blocks(self) -> int:
        return int(self.group_ptr.size - 1)

    @property
    def n_buffers(self) -> int:
        return int(self.chunk_buffer.max(initial=0)) + 1


def auto_block_size(n_states: int, n_threads: int) -> int:
    """``BLOCK_SIZE``, halved (down to ``MIN_BLOCK_SIZE``) until there are at least two
    blocks per chunk (``CHUNKS_PER_THREAD`` chunks per thread): large blocks amortise the
    per-run set-up of the vector loops, enough blocks keep the threads balanced.
    :func:`make_layout` passes ``LAYOUT_THREADS``, not the machine's thread count."""
    size = BLOCK_SIZE
    while size > MIN_BLOCK_SIZE and n_states < size * 2 * CHUNKS_PER_THREAD * n_threads:
        size //= 2
    return size


def auto_chunks(n_blocks: int) -> int:
    """The number of chunks of ``n_blocks`` blocks: ``CHUNKS_PER_THREAD * LAYOUT_THREADS``,
    or up to :data:`MAX_CHUNKS` of at least two blocks each on large problems.  A function
    of the problem's size only, never of the thread count (:data:`LAYOUT_THREADS`)."""
    return max(2, min(MAX_CHUNKS, max(CHUNKS_PER_THREAD * LAYOUT_THREADS, n_blocks // 2)))


def _colored_scatter_valid(
    blocks: np.ndarray, block_target_lo: np.ndarray, block_target_hi: np.ndarray
) -> bool:
    """Whether chunks ``blocks[i] .. blocks[i + 1]`` can scatter in two phases (even, odd)
    into one buffer: no two chunks of one phase share a target state.  ``block_target_lo``
    and ``_hi`` bound each block's scatter targets."""
    n_chunks = blocks.size - 1
    if n_chunks < 2:
        return n_chunks == 1
    target_lo = np.minimum.reduceat(block_target_lo, blocks[:-1])
    target_hi = np.maximum.reduceat(block_target_hi, blocks[:-1])
    return all(
        target_hi[i] < target_lo[j] or target_hi[j] < target_lo[i]
        for members in (range(0, n_chunks, 2), range(1, n_chunks, 2))
        for i in members
        for j in members
        if i < j
    )


def _direct_runs(neighbours_t: np.ndarray, key: np.ndarray, direct_min: int) -> np.ndarray:
    """Start and stop (flattened pairs ``start_0, stop_0, start_1, ...``) of each maximal
    run of at least ``direct_min`` consecutive states of equal ``key`` whose neighbours are
    consecutive too (:class:`Layout`); one pass over each row of ``neighbours_t``."""
    follows = key[1:] == key[:-1]  # follows[i]: state i + 1 may continue the run of i
    for row in neighbours_t:
        follows &= np.diff(row.astype(np.int64)) == 1
    edges = np.flatnonzero(np.diff(np.r_[0, follows.view(np.int8), 0]))
    first, last = edges[0::2], edges[1::2]  # states first .. last are a run (inclusive)
    keep = last - first + 1 >= direct_min
    runs = np.empty(2 * int(keep.sum()), dtype=np.int64)
    runs[0::2], runs[1::2] = first[keep], last[keep] + 1
    return runs


def make_layout(
    local: LocalTransitions,
    *,
    n_chunks: int | None = None,
    block_size: int | None = None,
    scatter: str = "auto",
    direct_min: int | None = None,
) -> Layout:
    """The internal numbering, the chunks and a race-free scatter plan.

    ``scatter="colored"`` runs even and odd chunks in two phases into one buffer; it is
    valid when no two chunks of one phase share a scatter target (checked: a ValueError if
    forced and invalid).  ``"private"`` gives every chunk its own buffer; ``"auto"`` prefers
    colored.  ``block_size`` defaults to :func:`auto_block_size` for ``LAYOUT_THREADS``.
    ``n_chunks`` defaults to the most chunks, from :func:`auto_chunks` halving down to
    ``CHUNKS_PER_THREAD * LAYOUT_THREADS`` (16), whose scatter is colored; where none is,
    and for ``scatter="private"``, 16 chunks with a private buffer each (fewer buffers to
    fill and sum).  Both are functions of the problem's size only, so that the results are
    the same bits whatever the number of threads (the thread count decides only which
    thread computes which chunk, ``chunk_order``).  Runs of at least ``direct_min``
    (default :data:`DIRECT_MIN`) states become direct groups.
    """
    if scatter not in ("auto", "colored", "private"):
        raise ValueError(f"scatter == {scatter!r}, must be 'auto', 'colored' or 'private'.")
    n_threads = numba.get_num_threads()  # who runs which chunk; the chunks themselves
    if block_size is None:  # (and so the bits) follow LAYOUT_THREADS only
        block_size = auto_block_size(local.n_states, LAYOUT_THREADS)
    if not (isinstance(block_size, int | np.integer) and block_size >= 1):
        raise ValueError(f"block_size == {block_size!r}, must be an integer >= 1.")
    if direct_min is None:
        direct_min = DIRECT_MIN
    if not (isinstance(direct_min, int | np.integer) and direct_min >= 2):
        raise ValueError(f"direct_min == {direct_min!r}, must be an integer >= 2.")
    n_states = local.n_states
    block_size = int(block_size)
    n_blocks = -(-n_states // block_size)
    automatic = n_chunks is None
    if not automatic:
        n_chunks = max(1, min(int(n_chunks), n_blocks))

    # Renumber inside blocks: states of one pattern become adjacent.
    block_of = np.arange(n_states, dtype=np.int64) // block_size
    key = block_of * (int(local.pattern.max(initial=0)) + 1) + local.pattern
    perm = np.argsort(key, kind="stable")
    inv = np.empty_like(perm)
    inv[perm] = np.arange(n_states)
    pattern = local.pattern[perm]
    neighbours_t = np.ascontiguousarray(inv[local.neighbours[perm]].T).astype(np.uint32)
    sorted_key = key[perm]
    runs = _direct_runs(neighbours_t, sorted_key, int(direct_min))
    starts = np.union1d(np.flatnonzero(np.r_[True, sorted_key[1:] != sorted_key[:-1]]), runs)
    starts = starts[starts < n_states]
    stops = np.r_[starts[1:], n_states]
    group_direct = np.isin(starts, runs[0::2])
    group_block = block_of[starts]
    group_ptr = np.zeros(n_blocks + 1, dtype=np.int64)
    np.cumsum(np.bincount(group_block, minlength=n_blocks), out=group_ptr[1:])

    # Chunks of whole blocks; the scatter targets of each chunk bound its conflicts.
    # Automatic: the most chunks (up to auto_chunks, halving down to the
    # CHUNKS_PER_THREAD * LAYOUT_THREADS of a small problem) whose two phases scatter
    # without conflicts, so that a wide grid (long rows: more targets per chunk) keeps the
    # one-buffer colored scatter; a function of the problem only, as the bits must be.
    block_starts = np.arange(n_blocks, dtype=np.int64) * block_size
    block_target_lo = np.minimum.reduceat(neighbours_t.min(axis=0), block_starts)
    block_target_hi = np.maximum.reduceat(neighbours_t.max(axis=0), block_starts)
    candidates = [n_chunks]
    if automatic:
        floor = min(CHUNKS_PER_THREAD * LAYOUT_THREADS, n_blocks)
        count = min(auto_chunks(n_blocks), n_blocks)
        candidates = [count]
        while count > floor:
            count = max(floor, count // 2)
            candidates.append(count)
        if scatter == "private":  # as many private buffers as "auto" falls back to
            candidates = [floor]
    for n_chunks in candidates:
        blocks = (np.arange(n_chunks + 1, dtype=np.int64) * n_blocks) // n_chunks
        valid = _colored_scatter_valid(blocks, block_target_lo, block_target_hi)
        if valid:
            break
    chunk_lo = blocks[:-1] * block_size
    chunk_hi = np.minimum(blocks[1:] * block_size, n_states)
    if scatter == "colored" and not valid:
        raise ValueError("scatter='colored' is invalid for this MDP: chunks' targets overlap.")
    colored = valid and scatter != "private"
    if colored:
        # Interleave each phase's chunks so that the static split of a parallel loop hands
        # neighbouring chunks (similarly loaded by a spreading distribution) to different
        # threads.
        phases = []
        for members in (np.arange(0, n_chunks, 2), np.arange(1, n_chunks, 2)):
            step = max(1, min(n_threads, members.size))
            phases.append(np.concatenate([members[r::step] for r in range(step)]))
        phase_ptr = np.array([0, phases[0].size, phases[0].size + phases[1].size])
        phase_chunks = np.concatenate(phases)
        chunk_buffer = np.zeros(n_chunks, dtype=np.int64)
    else:
        phase_ptr = np.array([0, n_chunks])
        phase_chunks = np.arange(n_chunks)
        chunk_buffer = np.arange(n_chunks, dtype=np.int64)
    return Layout(
        block_size=block_size,
        perm=perm,
        inv=inv,
        neighbours_t=neighbours_t,
        pattern=pattern.astype(np.uint32),
        group_ptr=group_ptr,
        group_pattern=pattern[starts].astype(np.uint32),
        group_start=(starts - group_block * block_size).astype(np.uint32),
        group_stop=(stops - group_block * block_size).astype(np.uint32),
        group_direct=group_direct,
        chunk_lo=chunk_lo.astype(np.int64),
        chunk_hi=chunk_hi.astype(np.int64),
        chunk_order=np.concatenate(
            [np.arange(r, n_chunks, n_threads) for r in range(min(n_threads, n_chunks))]
        ).astype(np.int64),
        chunk_buffer=chunk_buffer,
        phase_ptr=phase_ptr.astype(np.int64),
        phase_chunks=phase_chunks.astype(np.int64),
        colored=colored,
    )


# ---------------------------------------------------------------------- checkpointing
def plan_segments(
    horizon: int,
    n_states: int,
    bytes_per_step: int,
    budget_bytes: int | None = None,
) -> int:
    """Segment length ``k`` of the checkpointed pass for a memory budget.

    The pass keeps ``V_t`` at the multiples of ``k`` and ``V_H`` (about ``H / k`` vectors),
    ``V_0`` and two scratch vectors, plus ``k`` per-step items of ``bytes_per_step`` bytes
    (the values ``V_1 .. V_k`` of a segment, ``8 S``, or its policies, ``A S`` floats).
    ``k = H`` stores everything and recomputes nothing; it is chosen when it fits
    ``budget_bytes`` (default ``VALUE_MEMORY_BUDGET_BYTES``).  Otherwise every ``k``
    recomputes each step after the first segment once, on the states reachable by then,
    so a longer segment only saves that recomputation for ``t < k``, when few states are
    reachable from a point start, and costs memory that has to be touched: the ``k`` of
    least memory is chosen (terrain-512, horizon 1322: ``k = 17``, 0.56 GiB peak and
    4.9-5.3 s in a fresh process, against ``k = 215``, 1.8 GiB and 6.6-6.8 s for the
    longest segment that fits 1.5 GiB).

    The least ``k`` is found in ``O(H ** 0.25)`` evaluations and constant memory
    (:func:`_least_need`), the same ``k`` as a search of every ``k`` in ``1..H`` gives.
    """
    budget = VALUE_MEMORY_BUDGET_BYTES if budget_bytes is None else int(budget_bytes)
    horizon = int(horizon)
    if bytes_per_step != int(bytes_per_step) or bytes_per_step < 1:
        # _least_need's bound is exact for whole bytes only (a fractional one below 1 gave
        # k = horizon); every caller passes a whole number of bytes, 8 or more
        raise ValueError(f"bytes_per_step == {bytes_per_step!r}, must be a whole number >= 1.")
    bytes_per_step = int(bytes_per_step)
    per_vector = 8.0 * n_states
    per_step = float(bytes_per_step)

    def need(k: int) -> np.float64:
        # float64 arithmetic in the order the choice has always been made in (an array of
        # every k once: 16 GiB at horizon 2**31), so that every choice stays the same.
        return np.float64(per_vector * (float(-(-horizon // k)) + 3) + float(k) * per_step)

    if need(horizon) <= budget:
        return horizon
    return _least_need(horizon, n_states, bytes_per_step, need)


def _least_need(horizon: int, n_states: int, bytes_per_step: float, need) -> int:
    """The first ``k`` in ``1..horizon`` of least ``need(k) = 8 S (ceil(H / k) + 3) + k b``
    (in float64), in ``O(horizon ** 0.25)`` evaluations rather than ``horizon``.

    Among the ``k`` that share a value of ``ceil(H / k)``, ``need`` grows with ``k`` (also
    in rounded arithmetic), so only the first ``k`` of each such run can be the first
    minimum.  And ``need(k) >= 8 S H / k + b k + 24 S`` (exactly), a convex bound: every
    ``k`` whose bound exceeds ``need(k0)`` (a ``k0`` near the continuous minimum
    ``sqrt(8 S H / b)``), with a margin far above float64 rounding, has a larger ``need``
    than ``k0``.  The ``k`` left form one interval, found exactly in integers.
    """
    a = 8 * int(n_states)
    b = math.floor(bytes_per_step)
    if a <= 0:
        return 1  # need = k b: least at k = 1
    if b <= 0:
        return horizon  # need does not grow with k: least where ceil(H / k) = 1
    k0 = min(horizon, max(1, math.isqrt(a * horizon // b)))
    bound = need(k0)
    # k may be the minimum only if  a H / k + b k + 3 a <= w,  i.e.  b k^2 - (w - 3a) k + a H <= 0
    w = math.ceil(float(bound) * (1.0 + 1e-12)) + 1 - 3 * a
    disc = w * w - 4 * b * a * horizon
    if disc < 0:  # (cannot happen: k0 itself satisfies it)
        low, high = 1, horizon
    else:
        root = math.isqrt(disc)
        low = max(1, (w - root - 1) // (2 * b))
        high = min(horizon, -(-(w + root + 1) // (2 * b)))
    best_k, best = low, need(low)
    k = low
    while True:
        runs = -(-horizon // k)  # ceil(H / k)
        if runs == 1:
            break
        k = (horizon - 1) // (runs - 1) + 1  # the first k of the next run
        if k > high:
            break
        value = need(k)
        if value < best:
            best_k, best = k, value
    return best_k


#: Bytes of an ndarray object and its slot in a list or dict, beyond its data: each kept
#: vector of the pass is one array (the overhead matters for long horizons on tiny MDPs).
ARRAY_OVERHEAD_BYTES = 128


def _check_plan_memory(
    horizon: int,
    n_states: int,
    n_actions: int,
    spacing: int,
    keep_policy: bool,
    itemsize: int,
    checkpoint_every: int | None,
    scatter_buffers: int = 0,
) -> None:
    """Refuse a pass whose kept arrays cannot fit in memory, naming ``horizon``.

    The backward pass keeps ``V_t`` at the multiples of ``spacing``, ``V_H`` and ``V_0``,
    and for the first segment its ``spacing`` values or policies; a horizon of ``2**40`` on
    a small MDP needs millions of them (numpy's own ``MemoryError`` names nothing).  The
    forward pass adds ``scatter_buffers`` private arrivals vectors where the layout's
    scatter is not colored.
    """
    segment = min(spacing, horizon)
    vectors = -(-horizon // spacing) + 2 + (0 if keep_policy else segment)
    n_policies = segment if keep_policy else 0
    n_bytes = (
        vectors * (8 * n_states + ARRAY_OVERHEAD_BYTES)
        + n_policies * (n_actions * n_states * itemsize + ARRAY_OVERHEAD_BYTES)
        + 16 * n_states * n_actions  # the cost and the summed visitation
        + scatter_buffers * 8 * n_states
    )
    what = f"the compiled pass's {vectors} value vectors (checkpoints every {spacing} steps)"
    if n_policies:
        what += f" and {n_policies} policies"
    hint = (
        "; a larger checkpoint_every stores fewer"
        if checkpoint_every is not None and spacing * spacing < horizon
        else ""
    )
    check_memory(n_bytes, "horizon", horizon, what, hint)


def streamed_bytes(
    counts: dict, n_states: int, n_actions: int, n_neighbours: int, policy_itemsize: int
) -> int:
    """Main-memory bytes the kernel calls counted in ``counts`` stream, by a simple model.

    Per computed state: a backup reads the cost column ``8 A``, the neighbours ``4 M``, the
    pattern, ``V_{t+1}`` (each value once: its gathers hit cache), the terminal cost and
    writes ``V_t`` (``8 A + 4 M + 28``), plus the policy it stores (``A`` items).  A forward
    step reads the policy (or, recomputing it, the cost and ``V_{t+1}``), the neighbours,
    the pattern, updates ``total_sa`` (``16 A``) and the arrivals it scatters to (about 16);
    and every state, computed or not, streams its arrival, visit count and next buffer
    (36).  The ``counts["direct"]`` states of these calls that address their neighbours
    without an index (direct groups, :class:`Layout`) do not read the neighbours.
    Write-allocate traffic is not counted.
    """
    a, m = n_actions, n_neighbours
    backup = 8 * a + 4 * m + 28
    push = 16 * a + 4 * m + 4 + 16
    return int(
        counts["backup"] * backup
        + counts["backup_policy"] * (backup + a * policy_itemsize)
        + counts["forward_stored"] * (push + a * policy_itemsize)
        + counts["forward"] * (push + 8 * a + 8)
        + counts["steps"] * 36 * n_states
        - counts["direct"] * 4 * m
    )


# -------------------------------------------------------------------- the fused pass
def fused_kind(
    n_actions: int, n_neighbours: int, temperature: float, block_size: int, policy_itemsize: int
) -> int:
    """Which generated kernel of :mod:`maxent_grid._fused` fits (1-based), or 0 for none.

    One fits when its shape has ``n_actions`` actions and at least ``n_neighbours``
    neighbours, the temperature is positive (the hard minimum has its own tie rule), the
    blocks fit its workspace stride and policies are stored as float64.
    """
    if temperature <= 0.0 or block_size > _fused.STRIDE or policy_itemsize != 8:
        return 0
    for kind, (a, m) in enumerate(_fused.SHAPES, start=1):
        if a == n_actions and n_neighbours <= m:
            return kind
    return 0


def fused_weights(local: LocalTransitions, kind: int) -> np.ndarray:
    """The transition weights by neighbour ``(n_patterns, M, A)`` that kernel ``kind``
    reads, padded with zero weights to its ``M`` neighbours (an empty table for 0)."""
    n_patterns, n_nb, n_actions = local.dense.shape
    if kind == 0:
        return np.zeros((1, n_nb, n_actions))
    width = _fused.SHAPES[kind - 1][1]
    dense = np.zeros((n_patterns, width, n_actions))
    dense[:, :n_nb, :] = local.dense
    return dense


def sparse_weights(local: LocalTransitions, kind: int) -> tuple[np.ndarray, np.ndarray]:
    """``(slot, weight)``, each ``(n_patterns, A, SPARSE)``: the non-zero weights of each
    action by increasing neighbour, which the sparse kernels of shape ``kind`` read.

    An action with fewer non-zeros is padded with weight 0 at slot ``M`` (the kernel's
    neighbour count), a workspace row of zeros (:func:`_workspace`), so no padded term
    ever multiplies a neighbour's value (a zero weight times ``+inf`` would be NaN).  A
    pattern with more than ``SPARSE`` non-zeros in some action has ``slot[p, 0, 0] = -1``
    and is computed by the dense kernel; with ``kind == 0`` every pattern is so marked.
    """
    n_patterns, _, n_actions = local.dense.shape
    k = _fused.SPARSE
    slot = np.full((n_patterns, n_actions, k), -1, dtype=np.int64)
    weight = np.zeros((n_patterns, n_actions, k))
    if kind == 0:
        return slot, weight
    width = _fused.SHAPES[kind - 1][1]
    p_nz = np.repeat(np.arange(n_patterns), np.diff(local.nz_ptr))
    row = p_nz * n_actions + local.nz_action  # the non-zeros are sorted by (pattern, action)
    first = np.searchsorted(row, np.arange(n_patterns * n_actions))
    rank = np.arange(row.size) - first[row]
    too_many = np.zeros(n_patterns, dtype=bool)
    too_many[p_nz[rank >= k]] = True
    keep = (rank < k) & ~too_many[p_nz]
    slot[~too_many] = width
    slot[p_nz[keep], local.nz_action[keep], rank[keep]] = local.nz_neighbour[keep]
    weight[p_nz[keep], local.nz_action[keep], rank[keep]] = local.nz_weight[keep]
    return slot, weight


def fused_tables(local: LocalTransitions, kind: int) -> tuple[np.ndarray, ...]:
    """``(dense, slot, weight, fixed)`` of the generated kernels of shape ``kind``
    (:func:`fused_weights`, :func:`sparse_weights`), read-only; ``fixed[p]`` is whether
    pattern ``p``'s slots are the shape's ``FIXED_SLOTS`` (the interior cells of a grid with
    slip, and on a 4-connected one also cells blocked only east or west, whose staying put
    takes the blocked neighbour's place by number), which have kernels of their own."""
    dense = fused_weights(local, kind)
    slot, weight = sparse_weights(local, kind)
    fixed = np.zeros(slot.shape[0], dtype=np.bool_)
    if kind != 0:
        table = _fused.FIXED_SLOTS.get(_fused.SHAPES[kind - 1])
        if table is not None and slot.shape[1:] == np.shape(table):
            fixed = (slot == np.asarray(table)).all(axis=(1, 2))
    return tuple(_readonly(np.ascontiguousarray(a)) for a in (dense, slot, weight, fixed))


def _readonly(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.flags.writeable = False
    return view


def layout_of(
    mdp: TabularMDP,
    *,
    n_chunks: int | None = None,
    block_size: int | None = None,
    scatter: str = "auto",
) -> Layout:
    """:func:`make_layout` of ``mdp``'s :func:`local_transitions`, cached on ``mdp``."""
    key = (n_chunks, block_size, scatter, numba.get_num_threads())
    layouts = mdp.__dict__.setdefault("_kernel_layouts", {})
    if key not in layouts:
        layouts[key] = make_layout(
            local_transitions(mdp), n_chunks=n_chunks, block_size=block_size, scatter=scatter
        )
    return layouts[key]


@dataclass(frozen=True, eq=False)
class _Problem:
    """One finite-horizon problem in a :class:`Layout`'s numbering: what the kernels read.

    ``cost_t`` is ``(A, S)``; ``groups`` and ``nz`` are the layout's runs of one pattern and
    the patterns' non-zero weights; ``last_live`` the backward-reach bound of each block
    (see :func:`soft_backup`); ``fused_kind`` and ``tables`` the generated kernels, if any.
    """

    layout: Layout
    cost_t: np.ndarray
    terminal_cost: np.ndarray
    discount: float
    temperature: float
    neighbours_t: np.ndarray
    pattern: np.ndarray
    groups: tuple
    nz: tuple
    nz_weight: np.ndarray
    everywhere: np.ndarray
    last_live: np.ndarray
    fused_kind: int
    tables: tuple
    no_policy: np.ndarray

    def backup(self, v_next, v_out, first, t_now, policy_out=None) -> tuple[int, int]:
        """:func:`soft_backup` of ``V_t`` into ``v_out`` (and ``pi_t`` into ``policy_out``,
        ``(A, S)``, if given) on the blocks with ``first[b] <= t_now``; the number of
        states computed and of those that read no neighbour index."""
        lay = self.layout
        want = policy_out is not None
        return soft_backup(
            self.cost_t, self.neighbours_t, self.pattern, *self.groups, *self.nz,
            self.nz_weight, self.terminal_cost, self.discount, self.temperature,
            _readonly(v_next), v_out, lay.chunk_lo, lay.chunk_hi, lay.chunk_order,
            lay.block_size, first, self.last_live, t_now,
            policy_out if want else self.no_policy, want, self.fused_kind, self.tables,
        )  # fmt: skip


def _problem(
    mdp: TabularMDP,
    cost: np.ndarray,
    terminal_cost: np.ndarray,
    horizon: int,
    temperature: float,
    discount: float,
    lay: Layout | None = None,
    policy_dtype: type = np.float64,
    fused: bool = True,
) -> _Problem:
    """Lay out ``(mdp, cost, terminal_cost)`` for the kernels (``lay`` defaults to
    :func:`layout_of` ``mdp``); ``policy_dtype`` is the type of the policies stored."""
    local = local_transitions(mdp)
    if lay is None:
        lay = layout_of(mdp)
    perm, n_states, n_actions = lay.perm, mdp.n_states, mdp.n_actions
    cost_t = _readonly(np.ascontiguousarray(np.take(cost, perm, axis=0).T, dtype=np.float64))
    c_term = _readonly(np.ascontiguousarray(terminal_cost[perm], dtype=np.float64))
    nb_t, pat = _readonly(lay.neighbours_t), _readonly(lay.pattern)
    bs, n_blocks = lay.block_size, lay.n_blocks
    # Backward reach: V_t = +inf on every block whose states all need more than H - t
    # steps to reach a finite terminal cost (only when some terminal cost is infinite,
    # e.g. a goal enforced with +inf elsewhere); such blocks are filled, not computed.
    if np.isinf(c_term).any():
        to_finite = steps_to_finite(nb_t, pat, _readonly(np.isfinite(c_term)))
        padded = np.full(n_blocks * bs, UNREACHED, dtype=np.int64)
        padded[:n_states] = to_finite
        nearest = padded.reshape(n_blocks, bs).min(axis=1)
        last_live = np.where(nearest == UNREACHED, -1, horizon - np.minimum(nearest, horizon))
    else:
        last_live = np.full(n_blocks, horizon, dtype=np.int64)
    tau = float(temperature)
    itemsize = np.dtype(policy_dtype).itemsize
    kind = fused_kind(n_actions, nb_t.shape[0], tau, bs, itemsize) if fused else 0
    return _Problem(
        layout=lay,
        cost_t=cost_t,
        terminal_cost=c_term,
        discount=float(discount),
        temperature=tau,
        neighbours_t=nb_t,
        pattern=pat,
        groups=tuple(_readonly(getattr(lay, f"group_{name}")) for name in GROUP_FIELDS),
        nz=(
            _readonly(local.nz_ptr),
            _readonly(local.nz_neighbour.view(np.uint32)),
            _readonly(local.nz_action.view(np.uint32)),
        ),
        nz_weight=_readonly(local.nz_weight),
        everywhere=_readonly(np.zeros(n_blocks, dtype=np.int64)),
        last_live=_readonly(last_live.astype(np.int64)),
        fused_kind=kind,
        tables=fused_tables(local, kind),
        no_policy=np.zeros((1, 1), dtype=policy_dtype),
    )


def expected_visitation(
    mdp: TabularMDP,
    cost: np.ndarray,
    terminal_cost: np.ndarray,
    initial: np.ndarray,
    horizon: int,
    temperature: float,
    discount: float,
    *,
    checkpoint_every: int | None = None,
    store: str | None = None,
    policy_dtype: type = np.float64,
    budget_bytes: int | None = None,
    n_chunks: int | None = None,
    block_size: int | None = None,
    scatter: str = "auto",
    fused: bool = True,
    stats: dict | None = None,
    single_call: bool | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(sum_t discount**t rho_t, visits, V_0)`` of a finite-horizon problem (trusted input).

    The compiled body of :func:`maxent_grid.expected_visitation`, which validates the
    inputs.  ``store="policy"`` keeps each segment's policies (``policy_dtype``) so the
    forward step does no exponentials; ``store="values"`` keeps its values and recomputes
    ``Q`` in the forward step (less memory per step, so longer segments).  ``None``
    chooses ``"values"`` when every ``V_t`` fits the budget (one segment: nothing is
    recomputed, and the forward step's exponentials cost less than streaming stored
    policies: 15-24% faster on 80x80-320x320 8-connected grids, 3% at 448x448), else
    ``"policy"`` (at 640x640 the stored policies are as fast or faster).
    ``checkpoint_every`` fixes the segment length (else :func:`plan_segments` with
    ``budget_bytes``); ``n_chunks``, ``block_size`` and ``scatter`` tune the layout.
    ``fused=False`` keeps every block on the general backup (the generated per-shape
    kernels of :func:`fused_kind` give the same bits; this is for testing that).
    A ``stats`` dict receives counters: states computed by each kind of kernel call, the
    bytes they stream (:func:`streamed_bytes`), the segment length and the storage mode.

    Small problems (:func:`single_call_fits`) run in one compiled call instead
    (:func:`single_call_pass`), unless a layout or storage option is given, ``fused=False``
    or ``single_call=False``. ``single_call=True`` (for tests) insists on it whatever the
    size, ignoring the layout and storage options and ``stats``.
    """
    LAST_RUN.clear()  # describes this call once it returns (and nothing if it raises)
    if store not in (None, "policy", "values"):
        raise ValueError(f"store == {store!r}, must be None, 'policy' or 'values'.")
    n_states, n_actions = cost.shape
    if single_call is None:
        tuned = (checkpoint_every, store, budget_bytes, n_chunks, block_size, stats)
        single_call = (
            all(option is None for option in tuned)
            and scatter == "auto"
            and fused
            and np.dtype(policy_dtype) == np.float64
            and single_call_fits(mdp, horizon)
        )
    if single_call:
        return _single_call_expected_visitation(
            mdp, cost, terminal_cost, initial, horizon, temperature, discount
        )
    local = local_transitions(mdp)
    lay = layout_of(mdp, n_chunks=n_chunks, block_size=block_size, scatter=scatter)
    if store is None:
        all_values = checkpoint_every is None or int(checkpoint_every) >= horizon
        fits = plan_segments(horizon, n_states, 8 * n_states, budget_bytes) >= horizon
        store = "values" if all_values and fits else "policy"
    keep_policy = store == "policy"
    itemsize = np.dtype(policy_dtype).itemsize
    if checkpoint_every is None:
        per_step = n_actions * n_states * itemsize if keep_policy else 8 * n_states
        spacing = plan_segments(horizon, n_states, per_step, budget_bytes)
    else:
        spacing = max(1, min(int(checkpoint_every), horizon))
    _check_plan_memory(
        horizon, n_states, n_actions, spacing, keep_policy, itemsize, checkpoint_every,
        scatter_buffers=0 if lay.colored else lay.n_buffers,
    )  # fmt: skip

    stored_type = policy_dtype if keep_policy else np.float64
    prob = _problem(
        mdp, cost, terminal_cost, horizon, temperature, discount, lay, stored_type, fused
    )
    cost_t, c_term, gamma, tau = prob.cost_t, prob.terminal_cost, prob.discount, prob.temperature
    plain, nb_t, pat, groups = prob.nz_weight, prob.neighbours_t, prob.pattern, prob.groups
    nz = prob.nz
    bs, n_blocks, everywhere = lay.block_size, lay.n_blocks, prob.everywhere
    kind, tables = prob.fused_kind, prob.tables
    inv = lay.inv
    dist0 = np.ascontiguousarray(initial[lay.perm], dtype=np.float64)

    counts = {"backup": 0, "backup_policy": 0, "forward": 0, "forward_stored": 0, "steps": 0}
    counts["direct"] = 0
    # float32 rows do not sum to 1 exactly: renormalised on reading; float64 rows are used
    # as stored (normalised when stored, as the numpy path uses them).
    renormalise = keep_policy and itemsize < 8

    no_policy = np.zeros((1, 1), dtype=policy_dtype if keep_policy else np.float64)
    no_values = _readonly(np.zeros(1))

    def backup(v_next, v_out, first, t_now, policy_out=None):
        done, direct = prob.backup(v_next, v_out, first, t_now, policy_out)
        counts["backup" if policy_out is None else "backup_policy"] += done
        counts["direct"] += direct

    # Backward pass.  Kept: V_t at the multiples of k (and V_H, V_0), and for segment 0
    # either V_1 .. V_k or pi_0 .. pi_{k-1}.
    first_segment = min(spacing, horizon)
    policies = (
        [np.zeros((n_actions, n_states), dtype=policy_dtype) for _ in range(first_segment)]
        if keep_policy
        else []
    )
    stored: dict[int, np.ndarray] = {horizon: np.array(c_term)}
    scratch = (np.zeros(n_states), np.zeros(n_states))
    for t in range(horizon - 1, -1, -1):
        v_next = stored[t + 1] if t + 1 in stored else scratch[(t + 1) % 2]
        keep = t == 0 or t % spacing == 0 or (not keep_policy and t <= spacing)
        v_out = np.zeros(n_states) if keep else scratch[t % 2]
        if keep:
            stored[t] = v_out
        if keep_policy and t < first_segment:
            backup(v_next, v_out, everywhere, t, policies[t])
        else:
            backup(v_next, v_out, everywhere, t)
    values0 = stored.pop(0)

    # Forward pass, segment by segment.  Later segments are recomputed from their
    # checkpoint, only on blocks that the initial distribution can have reached.
    first = first_arrival_times(nb_t, pat, _readonly(dist0))
    padded = np.full(n_blocks * bs, UNREACHED, dtype=np.int64)
    padded[:n_states] = first
    block_first = _readonly(padded.reshape(n_blocks, bs).min(axis=1))
    pool = [] if keep_policy else [stored[t] for t in range(1, first_segment + 1)]

    total_sa_t = np.zeros((n_actions, n_states))
    total_s = np.zeros(n_states)
    arrive = [dist0.copy(), np.zeros(n_states), np.zeros(n_states)]
    private = None if lay.colored else np.zeros((lay.n_buffers, n_states))
    steps = (lay.chunk_lo, lay.chunk_hi, lay.chunk_buffer, lay.phase_ptr, lay.phase_chunks, bs)
    weight_t = 1.0
    for start in range(0, horizon, spacing):
        stop = min(start + spacing, horizon)
        if keep_policy:
            if start > 0:
                v_next = stored.pop(stop) if stop != horizon else stored[stop]
                for t in range(stop - 1, start - 1, -1):
                    backup(v_next, scratch[t % 2], block_first, t, policies[t - start])
                    v_next = scratch[t % 2]
        elif start == 0:
            values = {t: stored.pop(t) for t in range(1, stop + 1)}
        else:
            values = {stop: stored.pop(stop)}
            for i, t in enumerate(range(stop - 1, start, -1)):
                backup(values[t + 1], pool[i], block_first, t)
                values[t] = pool[i]
        for t in range(start, stop):
            prev, cur, nxt = arrive
            target = cur[None, :] if private is None else private
            flow = (_readonly(prev), target, nxt, total_sa_t, total_s, weight_t)
            if keep_policy:
                v_next, pol = no_values, _readonly(policies[t - start])
            else:
                v_next, pol = _readonly(values[t + 1]), _readonly(no_policy)
            lost, done, direct = forward_step(
                cost_t, nb_t, pat, *groups, *nz, plain, gamma, tau, v_next, pol, keep_policy,
                renormalise, *flow, *steps, kind, tables,
            )  # fmt: skip
            counts["forward_stored" if keep_policy else "forward"] += done
            counts["direct"] += direct
            counts["steps"] += 1
            if lost > 0.5 * LOST_MASS_TOLERANCE:  # summed in layout order: re-add, maybe raise
                policy_t = policies[t - start] if keep_policy else None
                v_t1 = None if keep_policy else values[t + 1]
                _check_stuck(local, lay, cost, gamma, v_t1, policy_t, prev, t)
            if private is not None:
                reduce_buffers(private, cur)
            arrive = [cur, nxt, prev]
            weight_t *= gamma
    total_s += weight_t * arrive[0]
    LAST_RUN.clear()
    LAST_RUN.update(counts, segment=spacing, store=store)
    LAST_RUN["bytes"] = streamed_bytes(
        counts, n_states, n_actions, nb_t.shape[0], itemsize if keep_policy else 8
    )
    if stats is not None:
        stats.update(counts)
        stats.update(segment=spacing, store=store, policy_dtype=np.dtype(policy_dtype).name)
        stats["bytes"] = streamed_bytes(
            counts, n_states, n_actions, nb_t.shape[0], itemsize if keep_policy else 8
        )
    return (
        np.ascontiguousarray(total_sa_t.T[inv]),
        total_s[inv],
        values0[inv],
    )


# ------------------------------------------------------------ values for other passes
def backward_values(
    mdp: TabularMDP,
    cost: np.ndarray,
    terminal_cost: np.ndarray,
    horizon: int,
    temperature: float,
    discount: float,
) -> Iterator[tuple[int, np.ndarray]]:
    """``(t, V_t)`` for ``t = H - 1, ..., 0`` (trusted input), in the original numbering.

    The compiled backups of :func:`expected_visitation`'s backward pass, on every state,
    for the passes that read only some rows of each ``Q_t`` and ``pi_t`` (anomaly scores,
    per-step surprise): they compute those rows from ``V_{t+1}``
    (:func:`maxent_grid.dp._backup_rows`).  Each ``V_t`` is a new array; ``V_H`` is
    ``terminal_cost``.  Memory: three value vectors.
    """
    prob = _problem(mdp, cost, terminal_cost, horizon, temperature, discount)
    inv = prob.layout.inv
    buffers = (np.array(prob.terminal_cost), np.zeros(mdp.n_states))
    for t in range(horizon - 1, -1, -1):
        v_next, v_out = buffers[(horizon - 1 - t) % 2], buffers[(horizon - t) % 2]
        prob.backup(v_next, v_out, prob.everywhere, t)
        yield t, v_out[inv]


def forward_values(
    mdp: TabularMDP,
    cost: np.ndarray,
    terminal_cost: np.ndarray,
    horizon: int,
    temperature: float,
    discount: float,
    checkpoint_every: int | None = None,
) -> Iterator[tuple[int, np.ndarray]]:
    """``(t, V_{t+1})`` for ``t = 0, ..., H - 1``, in time order (trusted input), in the
    original numbering, for a pass that reads some rows of each ``pi_t`` (sampling).

    The backward pass keeps ``V_t`` at the multiples of the segment length ``k``
    (``checkpoint_every``, else :func:`plan_segments` of the value vectors), and each
    segment's values are recomputed from its checkpoint when the pass reaches it: one
    extra backup per step after the first segment, on every state.  The memory is checked
    before anything is computed (:func:`_check_plan_memory`, naming ``horizon``), and the
    backward pass runs before this returns.
    """
    n_states = mdp.n_states
    if checkpoint_every is None:
        spacing = plan_segments(horizon, n_states, 8 * n_states)
    else:
        spacing = max(1, min(int(checkpoint_every), horizon))
    _check_plan_memory(horizon, n_states, mdp.n_actions, spacing, False, 8, checkpoint_every)
    prob = _problem(mdp, cost, terminal_cost, horizon, temperature, discount)
    inv, everywhere = prob.layout.inv, prob.everywhere
    first_segment = min(spacing, horizon)
    stored: dict[int, np.ndarray] = {horizon: np.array(prob.terminal_cost)}
    scratch = (np.zeros(n_states), np.zeros(n_states))
    for t in range(horizon - 1, 0, -1):  # V_0 is not needed
        v_next = stored[t + 1] if t + 1 in stored else scratch[(t + 1) % 2]
        keep = t % spacing == 0 or t <= first_segment
        v_out = np.zeros(n_states) if keep else scratch[t % 2]
        if keep:
            stored[t] = v_out
        prob.backup(v_next, v_out, everywhere, t)
    pool = [stored[t] for t in range(1, first_segment)]  # reused by the later segments

    def segments() -> Iterator[tuple[int, np.ndarray]]:
        for start in range(0, horizon, spacing):
            stop = min(start + spacing, horizon)
            if start == 0:
                segment = {t: stored.pop(t) for t in range(1, stop + 1)}
            else:
                segment = {stop: stored.pop(stop)}
                for i, t in enumerate(range(stop - 1, start, -1)):
                    prob.backup(segment[t + 1], pool[i], everywhere, t)
                    segment[t] = pool[i]
            for t in range(start, stop):
                yield t, segment[t + 1][inv]

    return segments()


@njit(parallel=True, **_JIT)
def _moments_blocks(
    zero_cost, neighbours_t, group_ptr, group_pattern, group_start, group_stop,
    nz_ptr, nz_neighbour, nz_action, nz_weight, policy, phi_t, mean, second,
    mean_out, second_out, chunk_lo, chunk_hi, block_size,
):  # fmt: skip
    """One step of the count moments' backward recursions (internal numbering), per feature
    ``k`` (moments ``(d, S)``, ``phi_t`` ``(d, A, S)``, ``policy`` ``(A, S)``)::

        mean_out[k, s]   = sum_a pi(a|s) (phi_k(s, a) + (P mean_k)(s, a))
        second_out[k, s] = sum_a pi(a|s) (phi_k(s, a) (phi_k(s, a) + 2 (P mean_k)(s, a))
                                          + (P second_k)(s, a))

    Each ``P mean_k`` and ``P second_k`` is the backup's gather and ``Q`` product
    (:func:`_gather`, :func:`_q_block` with a zero cost), vectorised over the runs of one
    pattern.  A zero policy row (a terminal state, where ``Q`` is ``+inf``, or no allowed
    action) gives 0: its entries are skipped, not multiplied."""
    n_actions = policy.shape[0]
    d = mean.shape[0]
    n_nb = neighbours_t.shape[0]
    stride = block_size
    for c in prange(chunk_lo.size):
        qm = np.empty((n_actions, block_size))
        qg = np.empty((n_actions, block_size))
        wm = np.empty(n_nb * stride)
        wg = np.empty(n_nb * stride)
        vm = wm.reshape((n_nb, stride))
        vg = wg.reshape((n_nb, stride))
        for s0 in range(chunk_lo[c], chunk_hi[c], block_size):
            b = s0 // block_size
            n = min(block_size, chunk_hi[c] - s0)
            for k in range(d):
                _gather(neighbours_t, mean[k], s0, n, wm, stride)
                _gather(neighbours_t, second[k], s0, n, wg, stride)
                _q_block(zero_cost, group_ptr, group_pattern, group_start, group_stop, nz_ptr,
                         nz_neighbour, nz_action, nz_weight, 1.0, b, s0, n, vm, qm)  # fmt: skip
                _q_block(zero_cost, group_ptr, group_pattern, group_start, group_stop, nz_ptr,
                         nz_neighbour, nz_action, nz_weight, 1.0, b, s0, n, vg, qg)  # fmt: skip
                mo = mean_out[k, s0 : s0 + n]
                go = second_out[k, s0 : s0 + n]
                for j in range(n):
                    mo[j] = 0.0
                    go[j] = 0.0
                for a in range(n_actions):
                    pa = policy[a, s0 : s0 + n]
                    fa = phi_t[k, a, s0 : s0 + n]
                    qma = qm[a, :n]
                    qga = qg[a, :n]
                    for j in range(n):
                        live = pa[j] != 0.0
                        f = fa[j]
                        q1 = qma[j] if live else 0.0
                        q2 = qga[j] if live else 0.0
                        mo[j] += pa[j] * (f + q1)
                        go[j] += pa[j] * (f * (f + 2.0 * q1) + q2)


def count_moments(
    mdp: TabularMDP,
    cost: np.ndarray,
    terminal_cost: np.ndarray,
    horizon: int,
    temperature: float,
    phi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``M_0`` and ``G_0`` ``(S, d)``: the mean and second moment of the feature counts
    ``F = sum_t phi(s_t, a_t)`` of the soft model from each start state (trusted input,
    discount 1), in the original numbering.

    The recursions of :func:`maxent_grid.anomaly._count_moments_from` (``phi`` of shape
    ``(S, A, d)``, scaled by the caller), each step's ``pi_t`` from the compiled backup that
    stores the policy (:func:`soft_backup`), and the moments by :func:`_moments_blocks`:
    equal to the numpy path's to rounding.  Memory: two value vectors, one policy, a zero
    cost, the features and four ``(d, S)`` moment arrays, whatever the horizon.
    """
    prob = _problem(mdp, cost, terminal_cost, horizon, temperature, 1.0)
    lay = prob.layout
    n_states, n_actions, d = phi.shape
    # feature-major, in the layout's numbering: phi_t[k, a, i] = phi(perm[i], a, k)
    phi_t = _readonly(np.ascontiguousarray(np.transpose(phi[lay.perm], (2, 1, 0)), dtype=float))
    zero_cost = _readonly(np.zeros((n_actions, n_states)))
    values = (np.array(prob.terminal_cost), np.zeros(n_states))
    policy = np.zeros((n_actions, n_states))
    moments = [np.zeros((d, n_states)) for _ in range(4)]
    for t in range(horizon - 1, -1, -1):
        v_next, v_out = values[(horizon - 1 - t) % 2], values[(horizon - t) % 2]
        prob.backup(v_next, v_out, prob.everywhere, t, policy)
        mean, second, mean_out, second_out = moments
        _moments_blocks(
            zero_cost, prob.neighbours_t, *prob.groups[:4], *prob.nz, prob.nz_weight,
            _readonly(policy), phi_t, _readonly(mean), _readonly(second), mean_out,
            second_out, lay.chunk_lo, lay.chunk_hi, lay.block_size,
        )  # fmt: skip
        moments = [mean_out, second_out, mean, second]
    return moments[0].T[lay.inv], moments[1].T[lay.inv]


def _check_stuck(local, lay, cost, gamma, v_next, policy, dist, t):
    """Raise the numpy path's error if more than ``LOST_MASS_TOLERANCE`` of the mass sits on
    non-terminal states with no allowed action, summed in state order as the numpy path and
    the single call sum it (the same number wherever ``D_t`` is the same to the bit, as at
    ``t = 0``; later, ``D_t`` itself differs by rounding between the passes); name those
    states."""
    mass = dist[lay.inv]  # original numbering
    candidates = np.flatnonzero((mass > 0) & (local.pattern != 0))
    if policy is not None:
        zero_row = policy.sum(axis=0)[lay.inv[candidates]] == 0
    else:
        values = v_next[lay.inv]
        pid = local.pattern[candidates]
        reach = values[local.neighbours[candidates]]  # (n, M)
        dense = local.dense[pid]  # (n, M, A)
        with np.errstate(invalid="ignore"):
            expected = np.where(dense > 0, dense * reach[:, :, None], 0.0).sum(axis=1)
        zero_row = np.isinf(cost[candidates] + gamma * expected).all(axis=1)
    _check_lost_mass(mass, candidates[zero_row], t)  # the numpy path's rule and text


# ------------------------------------------------------- the single-call pass (small)
#: ``expected_visitation`` runs small problems in one compiled call, on one thread, when
#: ``n_states * n_actions * horizon`` is at most this (its stored policies then take at most
#: 64 MiB).  Below it the per-step costs of the blocked pass (a Python loop launching
#: parallel kernels, about 25 us a step, and the layout's renumbering) outweigh its two
#: threads; see ``benchmarks/README.md`` for the crossover.
SINGLE_CALL_MAX_WORK = 2**23
#: ... and ``n_states * n_actions`` at most this: a large grid at a short horizon takes the
#: blocked pass, which needs no sparse operators of its own (the single call's padded
#: ``P`` and ``P^T`` take about 32 bytes per transition, cached on the MDP).
SINGLE_CALL_MAX_PAIRS = 2**18
#: The padded operators of the single call may hold at most this many times the entries
#: of ``P`` (plus one per row): a state that very many pairs reach (a "reset" state) would
#: otherwise pad every row of ``P^T`` to its in-degree.
SINGLE_CALL_MAX_PADDING = 4


def _padded_rows(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, order, pad: int):
    """CSR rows ``order`` as ``(K, len(order))`` index and weight arrays, ``K`` the longest
    row, entries in the CSR's own order, padded with weight 0 at index ``pad``."""
    lengths = np.diff(indptr)[order]
    width = int(lengths.max(initial=0))
    index = np.full((width, order.size), pad, dtype=np.int64)
    weight = np.zeros((width, order.size))
    k = np.arange(width)[:, None]
    live = k < lengths[None, :]
    where = indptr[order][None, :] + k
    index[live] = indices[where[live]]
    weight[live] = data[where[live]]
    return _readonly(index), _readonly(weight)


def _single_call_operators(mdp: TabularMDP) -> tuple[np.ndarray, ...] | None:
    """``P`` and ``P^T`` of the numpy path, action-major and padded, cached on the MDP;
    ``None`` when padding would take more than ``SINGLE_CALL_MAX_PADDING`` times the
    entries of ``P``.

    Row ``a * S + s`` of the first pair holds ``P(. | s, a)`` (successors in the numpy
    CSR's order, then weight-0 entries pointing at the extra zero value ``V[S]``); row
    ``s'`` of the second pair the arrivals at ``s'`` (in the order of the numpy path's
    transpose), by the action-major index ``a * S + s`` of the pair they come from, padded
    to the extra zero ``rho[S A]``.  The fixed row width takes the branches out of the inner
    loops (24 against 11.5 ns per state for ``Q`` on an 8-connected grid); the padding adds
    exact zeros, so the sums keep the numpy path's bits.
    """
    cached = mdp.__dict__.get("_single_call_operators")
    if cached is False:
        return None
    if cached is None:
        from .dp import _operators

        forward, transpose, _ = _operators(mdp)
        n_states, n_actions = mdp.n_states, mdp.n_actions
        n_pairs = n_states * n_actions
        padded = (  # Python integers: no int32 overflow
            int(np.diff(forward.indptr).max(initial=0)) * n_pairs
            + int(np.diff(transpose.indptr).max(initial=0)) * n_states
        )
        if padded > SINGLE_CALL_MAX_PADDING * 2 * forward.nnz + n_pairs + n_states:
            mdp.__dict__["_single_call_operators"] = False
            return None
        rows = (np.arange(n_actions)[:, None] + n_actions * np.arange(n_states)[None, :]).ravel()
        q_index, q_weight = _padded_rows(
            forward.indptr, forward.indices, forward.data, rows, n_states
        )
        # numpy's column s * A + a of the transpose is our pair a * S + s
        column = transpose.indices.astype(np.int64)
        column = (column % n_actions) * n_states + column // n_actions
        d_index, d_weight = _padded_rows(
            transpose.indptr, column, transpose.data, np.arange(n_states), n_states * n_actions
        )
        terminal = _readonly(np.flatnonzero(mdp.terminal).astype(np.int64))
        cached = (q_index, q_weight, d_index, d_weight, terminal)
        mdp.__dict__["_single_call_operators"] = cached
    return cached


# The single-call pass's kinds of memory (see tagged_access): each array keeps one kind in
# every tagged access and the buffers that swap roles share theirs.  What a padded product
# reads (V, rho) is one kind, what it writes (Q and pi_t, D) another, total_sa a third;
# what the pass never writes (operators, costs) is kernel input.
_load_operand, _store_operand = tagged_access("single call: V and rho")
_load_product, _store_product = tagged_access("single call: Q, pi_t and D")
_load_totals, _store_totals = tagged_access("single call: total_sa")


@njit(**EXACT_JIT)
def _padded_product(index, weight, x, out):
    """``out[r] = sum_k weight[k, r] x[index[k, r]]``, summed over ``k`` in order from 0
    (the numpy CSR product's order: the padding adds exact zeros)."""
    for r in range(out.size):
        _store_product(out, r, 0.0)
    for k in range(index.shape[0]):
        index_k, weight_k = index[k], weight[k]
        for r in range(out.size):
            term = load_input(weight_k, r) * _load_operand(x, load_input(index_k, r))
            _store_product(out, r, _load_product(out, r) + term)


@njit(**EXACT_JIT)
def single_call_pass(
    q_index, q_weight, d_index, d_weight, terminal_index, cost_t, terminal_cost, initial,
    discount, temperature, policy, total_sa_t, total_s, values0, dist_out,
):  # fmt: skip
    """The whole finite-horizon pass in one call (trusted input, the numpy path's sums).

    ``q_index, q_weight`` and ``d_index, d_weight`` are the padded action-major ``P`` and
    ``P^T`` of :func:`_single_call_operators`; ``cost_t`` is ``(A, S)``.  ``Q`` and
    ``D_{t+1}`` are summed in the order of the numpy path's sparse products (no fused
    multiply-adds); the softmin is :func:`_softmin_block`'s.  ``policy`` ``(H, A, S)``
    receives every ``pi_t``; ``total_sa_t`` ``(A, S)``, ``total_s`` and ``values0`` (zeroed
    by the caller) the results.  Returns ``-1``, or the first time ``t`` at which more
    than ``LOST_MASS_TOLERANCE`` of the mass sat on non-terminal states with no allowed
    action (then ``dist_out`` holds ``D_t``).  The loops' memory accesses are tagged
    (:func:`maxent_grid._kernel_math.tagged_access`) so that they vectorise: ``Q`` took
    7.5 against 11.6 ns per state on an 8-connected grid.
    """
    horizon, n_actions, n_states = policy.shape
    n_pairs = n_actions * n_states
    cost = cost_t.reshape(n_pairs)
    row_min = np.empty(n_states)
    shift = np.empty(n_states)
    total = np.empty(n_states)
    v_now = np.zeros(n_states + 1)  # entry S: the padding's zero
    v_next = np.zeros(n_states + 1)
    v_next[:n_states] = terminal_cost
    is_terminal = np.zeros(n_states, dtype=np.bool_)
    is_terminal[terminal_index] = True
    dead_rows = np.zeros(horizon, dtype=np.bool_)  # a non-terminal state with no action
    for t in range(horizon - 1, -1, -1):
        q = policy[t]  # Q, then pi_t in place
        acc = q.reshape(n_pairs)
        _padded_product(q_index, q_weight, v_next, acc)
        if discount != 1.0:
            for r in range(n_pairs):
                _store_product(acc, r, _load_product(acc, r) * discount)
        for r in range(n_pairs):
            _store_product(acc, r, _load_product(acc, r) + load_input(cost, r))
        _softmin_block(q, n_states, temperature, row_min, shift, total, v_now, True)
        for s in range(n_states):
            if row_min[s] == np.inf and not is_terminal[s]:
                dead_rows[t] = True
        for g in terminal_index:
            v_now[g] = terminal_cost[g]
            for a in range(n_actions):
                q[a, g] = 0.0
        v_now, v_next = v_next, v_now
    values0[:] = v_next[:n_states]

    dist = initial.copy()
    arrived = initial.copy()
    nxt = np.empty(n_states)
    rho = np.zeros(n_pairs + 1)  # entry S A: the padding's zero
    weight_t = 1.0
    for t in range(horizon):
        pi = policy[t]
        if dead_rows[t]:
            lost = 0.0
            for s in range(n_states):
                if not is_terminal[s]:
                    row = 0.0
                    for a in range(n_actions):
                        row += pi[a, s]
                    lost += dist[s] if row == 0.0 else 0.0
            if lost > LOST_MASS_TOLERANCE:
                dist_out[:] = dist
                return t
        for a in range(n_actions):  # terminal rows of pi_t are 0: rho is 0 there
            pa = pi[a]
            ta = total_sa_t[a]
            base = a * n_states
            for s in range(n_states):
                r = _load_product(dist, s) * _load_product(pa, s)
                _store_operand(rho, base + s, r)
                _store_totals(ta, s, _load_totals(ta, s) + weight_t * r)
        _padded_product(d_index, d_weight, rho, nxt)
        for s in range(n_states):
            total_s[s] += weight_t * arrived[s]
            arrived[s] = nxt[s]
        for g in terminal_index:
            nxt[g] += dist[g]
            arrived[g] = nxt[g] - dist[g]
        dist, nxt = nxt, dist
        weight_t *= discount
    for s in range(n_states):
        total_s[s] += weight_t * arrived[s]
    return -1


def single_call_fits(mdp: TabularMDP, horizon: int) -> bool:
    """Whether :func:`expected_visitation` runs :func:`single_call_pass` (see
    ``SINGLE_CALL_MAX_WORK``, ``SINGLE_CALL_MAX_PAIRS`` and ``SINGLE_CALL_MAX_PADDING``)."""
    pairs = mdp.n_states * mdp.n_actions
    return (
        pairs * horizon <= SINGLE_CALL_MAX_WORK
        and pairs <= SINGLE_CALL_MAX_PAIRS
        and _single_call_operators(mdp) is not None
    )


def _single_call_expected_visitation(mdp, cost, terminal_cost, initial, horizon, tau, gamma):
    """:func:`expected_visitation` of a small problem by :func:`single_call_pass`."""
    n_states, n_actions = cost.shape
    operators = _single_call_operators(mdp)
    if operators is None:
        raise ValueError("single_call=True: this MDP's padded operators would be too large.")
    policy = np.empty((horizon, n_actions, n_states))
    total_sa_t = np.zeros((n_actions, n_states))
    total_s = np.zeros(n_states)
    values0 = np.zeros(n_states)
    dist = np.zeros(n_states)
    # inputs read-only, outputs writeable, always: one compiled signature (an unpickled
    # MDP's cached operators, or a caller's read-only array, would compile another)
    inputs = [np.ascontiguousarray(a, dtype=np.float64) for a in (cost.T, terminal_cost, initial)]
    failed = single_call_pass(
        *(_readonly(a) for a in operators), *(_readonly(a) for a in inputs), gamma, tau,
        policy, total_sa_t, total_s, values0, dist,
    )  # fmt: skip
    if failed >= 0:  # the kernel found more than the tolerance: name the states
        dead = (policy[failed].sum(axis=0) == 0) & (dist > 0) & ~mdp.terminal
        _check_lost_mass(dist, np.flatnonzero(dead), failed)
        raise AssertionError("the kernel's lost mass and _check_lost_mass's differ")
    counts = {"backup": 0, "backup_policy": n_states * horizon, "forward": 0}
    counts.update(forward_stored=n_states * horizon, steps=horizon, direct=0)
    LAST_RUN.clear()
    LAST_RUN.update(counts, segment=horizon, store="single call")
    LAST_RUN["bytes"] = single_call_bytes(operators, n_states, n_actions, horizon)
    return np.ascontiguousarray(total_sa_t.T), total_s, values0


def single_call_bytes(operators, n_states: int, n_actions: int, horizon: int) -> int:
    """Bytes :func:`single_call_pass` reads and writes, by the model of
    :func:`streamed_bytes`: per step, the backward half reads the padded ``P`` (16 bytes
    per entry), the costs and ``V_{t+1}`` and writes ``pi_t`` and ``V_t``; the forward half
    reads ``pi_t``, the padded ``P^T`` and ``D_t``, writes ``rho`` and updates
    ``total_sa``, ``D_{t+1}`` and the visits.  Small problems run in cache, so this is
    traffic, not main-memory bytes."""
    entries = operators[0].size + operators[2].size
    pairs = n_states * n_actions
    return int(horizon * (16 * entries + 8 * pairs * 5 + 8 * n_states * 6))
