"""Generator of :mod:`maxent_grid._fused`, the soft Bellman backup fused per state.

Run ``python -m maxent_grid._fused_source`` to rewrite ``maxent_grid/_fused.py``; a test
checks that the committed file is what this module renders.

Why generated code
------------------
The general backup of :mod:`maxent_grid._kernels` makes a dozen passes over a block's
buffers (fill ``Q``, one multiply-add pass per non-zero transition weight, the cost pass,
the row minimum, the exponentials, the normalisation).  A backup that keeps the
``A`` values of ``Q`` of one state in registers does all of it in one loop, but LLVM only
vectorises that loop over the states if the ``A x M`` weights and the ``A`` accumulators
are separate scalars.  numba has no templates, so each supported shape
``(n_actions, n_neighbours)`` gets its own straight-line source, written out here.

What each generated function computes (the general path's arithmetic, bit for bit)
--------------------------------------------------------------------------------------
For the states ``j`` of one run of a pattern, with ``W = dense[pattern]`` ``(M, A)``::

    Q[a] = ((0.0 + W[0, a] v_0) + W[1, a] v_1) + ... ) * discount + c[a]
    V    = softmin: shift = min_a Q[a] (0 if +inf), e[a] = exp((Q[a] - shift) / -tau),
           V = shift - tau log(sum_a e[a])          (+inf if the sum is 0)
    pi   = e[a] / sum_a e[a]                        (only in the ``_policy`` variant)

The sum over the neighbours runs in the order of the numpy path's sparse product (the
neighbours are sorted by state); the zero weights of the dense table add exact zeros, so
``Q`` is the numpy path's ``Q`` bit for bit.  A zero weight times ``+inf`` would be NaN,
so the caller uses these dense functions only on blocks whose neighbour values are all
finite.
The neighbour values come from a workspace with rows ``STRIDE`` apart (one row per
neighbour); a shape with fewer neighbours pads the table with zero weights.

Each shape also has a *sparse* variant (``backup_AxM_sparse``), for patterns whose actions
each have at most ``SPARSE`` non-zero weights: ``Q[a]`` sums only those, by increasing
neighbour (slots ``slot_p[a, k]``, weights ``weight_p[a, k]``), padded with weight 0 on
the workspace's zero row ``M``.  Dropping a zero term changes no bit (``x + 0 v = x``, as
the partial sums start from ``0.0 + ...`` and are never ``-0.0``), so it is the dense
kernel's ``Q`` (and the general path's) with fewer operations, and as no value is
multiplied by a zero weight, ``+inf`` neighbour values are allowed.

Each shape also has a *fixed* variant (``backup_AxM_sparse_fixed``) for the one slot table
``FIXED_SLOTS[(A, M)]`` that most states of a grid with slip share: an interior cell, whose
neighbours sorted by state are always in the same directions (``NW, N, NE, W, E, SW, S, SE``
for 8 moves, ``N, W, E, S`` for 4; on a 4-connected grid a cell blocked only east or west
has the same table, staying put taking the blocked neighbour's place by number). Its slots
are literals, so each state loads its ``M`` neighbour values once instead of ``A x SPARSE``
times, and LLVM keeps the loop's addresses in registers (the variant with run-time slots
spills them); same terms, same order, same bits. On the benchmark's 1000 x 1000 map 78% of
the states take it: a backup is 5% faster (0-8% when it stores the policy, which varies most
from run to run).

The fixed kernels also have a *direct* variant (``backup_AxM_sparse_fixed_direct``) for
runs whose neighbours are runs too (the layout's direct groups: the interior cells of the rows
of an open grid): it reads neighbour ``m`` of the run's ``j``-th state from ``V_{t+1}``, at
``neighbours_t[m, c_lo] + j``, so the block's gather skips those states. Same values, same
terms, same bits; on an open 1000 x 1000 map backups take 19-23% less.

The forward step from a stored policy gets the same treatment (``forward_AxM``): for each
state, ``rho[a] = D pi[a]``, ``total_sa[a] = fma(step_weight, rho[a], total_sa[a])``, the
row sum of ``pi`` (which finds rows with no allowed action) and the flow to each neighbour
``f[m] = fma(W[m, a], rho[a], f[m])`` over the actions in increasing order, written to
the workspace for the caller's scatter; again the general path's arithmetic exactly.

Every load and store in these loops is tagged input, output or accumulator memory
(:mod:`maxent_grid._kernel_math`), which is what lets LLVM vectorise them.
"""

from __future__ import annotations

import sys
from pathlib import Path

#: ``(n_actions, n_neighbours)`` of the generated kernels: 8-connected grids (8 moves, up
#: to 8 distinct successors) and 4-connected grids (4 moves, up to 5 with staying put).
SHAPES = ((8, 8), (4, 5))
#: Non-zero transition weights per action of the sparse kernels (a grid's slip model: the
#: intended move and the two next to it).
SPARSE = 3
#: Distance between workspace rows: the largest block of the kernels' layout (4096) plus
#: 8.  Rows exactly 32 KiB apart put the eight neighbour values of a state in one set of
#: the 8-way L1 cache; 64 bytes more spread them over eight sets (backups 3% faster on one
#: thread, 1-4% on two, N = 1000; the same bits).
STRIDE = 4104
#: The slot table ``[a][k]`` of the fixed kernels of each shape: that of an interior cell of
#: a grid with slip, action ``a`` reaching its intended neighbour and the two beside it.
#: 8 moves (N, NE, E, SE, S, SW, W, NW) over the neighbours NW, N, NE, W, E, SW, S, SE;
#: 4 moves (N, E, S, W) over N, W, E, S.
FIXED_SLOTS = {
    (8, 8): (
        (0, 1, 2),
        (1, 2, 4),
        (2, 4, 7),
        (4, 6, 7),
        (5, 6, 7),
        (3, 5, 6),
        (0, 3, 5),
        (0, 1, 3),
    ),
    (4, 5): ((0, 1, 2), (0, 2, 3), (1, 2, 3), (0, 1, 3)),
}

HEADER = '''\
"""The soft Bellman backup fused per state, one function per shape (GENERATED FILE).

Do not edit: written by ``python -m maxent_grid._fused_source``, whose docstring explains
what the functions compute and why they are generated.  A test checks that this file is
what the generator writes.
"""

import numpy as np
from numba import njit

from ._kernel_math import (
    EXACT_JIT,
    exp_nonpositive,
    fma,
    load_accumulator,
    load_input,
    softmin_value,
    store_accumulator,
    store_output,
)

#: Distance between the rows of the neighbour-value workspace.
STRIDE = {stride}
#: The shapes ``(n_actions, n_neighbours)`` that have a fused kernel.
SHAPES = {shapes}
#: Non-zero weights per action of the sparse kernels.
SPARSE = {sparse}
#: The slot tables of the fixed kernels, by shape.
FIXED_SLOTS = {fixed}
'''


def _signature(name: str, args: str) -> str:
    """``def name(args):`` on one line, or one argument per line as ruff formats it."""
    signature = f"def {name}({args}):"
    if len(signature) <= 100:
        return signature
    return "\n".join([f"def {name}("] + [f"    {a}," for a in args.split(", ")] + ["):"])


def _prologue(
    name: str, args: str, doc: str, n_actions: int, n_neighbours: int, dense: bool = True
) -> list[str]:
    """Decorator, signature, docstring and (``dense``) the weight table as scalars
    ``w{m}_{a}``."""
    lines = [
        "",
        "",
        "@njit(**EXACT_JIT)",
        _signature(name, args),
        f'    """{doc} ({n_actions} actions, {n_neighbours} neighbours)."""',
    ]
    for m in range(n_neighbours if dense else 0):
        for a in range(n_actions):
            lines.append(f"    w{m}_{a} = dense_p[{m}, {a}]")
    return lines


def _function(
    n_actions: int,
    n_neighbours: int,
    policy: bool,
    sparse: bool,
    fixed: bool = False,
    direct: bool = False,
) -> list[str]:
    """The backup kernel of one shape: dense, sparse or (``fixed``) sparse with the literal
    slots ``FIXED_SLOTS``; a ``direct`` fixed kernel reads ``V_{t+1}`` itself, neighbour
    ``m`` of the run's ``j``-th state at ``neighbours_t[m, c_lo] + j``."""
    name = f"backup_{n_actions}x{n_neighbours}" + ("_sparse" if sparse else "")
    name += ("_fixed" if fixed else "") + ("_direct" if direct else "")
    name += "_policy" if policy else ""
    table = "weight_p" if fixed else "slot_p, weight_p" if sparse else "dense_p"
    source = "v_next, neighbours_t, c_lo" if direct else "vl, c_lo, j_lo"
    args = f"{table}, cost_t, {source}, width, discount, scale, temperature, v_out, out_lo"
    if policy:
        args += ", policy, pol_lo"
    what = " of the ``width`` states of one run"
    if sparse:
        what = (
            " of a run in the slots FIXED_SLOTS"
            if fixed
            else f" of a run, {SPARSE} weights per action"
        )
    if direct:
        what = " of a run in FIXED_SLOTS with runs of neighbours"
    doc = ("V_t and pi_t" if policy else "V_t") + what
    lines = _prologue(name, args, doc, n_actions, n_neighbours, dense=not sparse)
    slots = FIXED_SLOTS[(n_actions, n_neighbours)] if fixed else ()
    used = sorted({m for row in slots for m in row}) if fixed else range(n_neighbours)
    if direct:
        for m in used:
            lines.append(f"    o{m} = np.int64(neighbours_t[{m}, c_lo])")
    if sparse:
        for a in range(n_actions):
            for k in range(SPARSE):
                if not fixed:
                    lines.append(f"    o{a}_{k} = slot_p[{a}, {k}] * {STRIDE} + j_lo")
                lines.append(f"    u{a}_{k} = weight_p[{a}, {k}]")
    for a in range(n_actions):
        lines.append(f"    c{a} = cost_t[{a}]")
    if policy:
        for a in range(n_actions):
            lines.append(f"    p{a} = policy[{a}]")
    lines.append("    for j in range(width):")
    if direct:
        for m in used:
            lines.append(f"        v{m} = load_input(v_next, o{m} + j)")
    elif fixed or not sparse:
        for m in used:
            lines.append(f"        v{m} = load_input(vl, {m * STRIDE} + j_lo + j)")
    for a in range(n_actions):
        if fixed:
            lines.append(f"        q{a} = 0.0 + u{a}_0 * v{slots[a][0]}")
            for k in range(1, SPARSE):
                lines.append(f"        q{a} = q{a} + u{a}_{k} * v{slots[a][k]}")
        elif sparse:
            lines.append(f"        q{a} = 0.0 + u{a}_0 * load_input(vl, o{a}_0 + j)")
            for k in range(1, SPARSE):
                lines.append(f"        q{a} = q{a} + u{a}_{k} * load_input(vl, o{a}_{k} + j)")
        else:
            lines.append(f"        q{a} = 0.0 + w0_{a} * v0")
            for m in range(1, n_neighbours):
                lines.append(f"        q{a} = q{a} + w{m}_{a} * v{m}")
        lines.append(f"        q{a} = q{a} * discount + load_input(c{a}, c_lo + j)")
    lines.append("        low = q0")
    for a in range(1, n_actions):
        lines.append(f"        low = q{a} if q{a} < low else low")
    lines.append("        shift = low if low < np.inf else 0.0")
    for a in range(n_actions):
        lines.append(f"        e{a} = exp_nonpositive((q{a} - shift) * scale)")
    lines.append("        total = e0")
    for a in range(1, n_actions):
        lines.append(f"        total = total + e{a}")
    lines.append(
        "        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))"
    )
    if policy:
        lines.append("        inverse = 1.0 / total if total > 0.0 else 1.0")
        for a in range(n_actions):
            lines.append(f"        store_output(p{a}, pol_lo + j, e{a} * inverse)")
    return lines


def _forward_function(n_actions: int, n_neighbours: int) -> list[str]:
    """``rho = mass * pi`` from a stored policy, ``total_sa += step_weight * rho``, the row
    sums of ``pi`` and the flow ``P^T rho`` by neighbour, in one loop."""
    name = f"forward_{n_actions}x{n_neighbours}"
    args = "dense_p, policy, p_lo, mass, total_sa_t, step_weight, s_lo, j_lo, width, flow, totals"
    doc = "rho_t, its sum into total_sa and its flow by neighbour"
    lines = _prologue(name, args, doc, n_actions, n_neighbours)
    for a in range(n_actions):
        lines.append(f"    p{a} = policy[{a}]")
        lines.append(f"    t{a} = total_sa_t[{a}]")
    lines.append("    for j in range(width):")
    lines.append("        d = load_input(mass, j_lo + j)")
    lines.append("        s = s_lo + j")
    for a in range(n_actions):
        lines.append(f"        pi{a} = load_input(p{a}, p_lo + j)")
    lines.append("        row = 0.0 + pi0")
    for a in range(1, n_actions):
        lines.append(f"        row = row + pi{a}")
    lines.append("        store_output(totals, j_lo + j, row)")
    for a in range(n_actions):
        lines.append(f"        r{a} = d * pi{a}")
        lines.append(
            f"        store_accumulator(t{a}, s, fma(step_weight, r{a}, load_accumulator(t{a}, s)))"
        )
    for m in range(n_neighbours):
        lines.append(f"        f{m} = fma(w{m}_0, r0, 0.0)")
        for a in range(1, n_actions):
            lines.append(f"        f{m} = fma(w{m}_{a}, r{a}, f{m})")
        lines.append(f"        store_output(flow, {m * STRIDE} + j_lo + j, f{m})")
    return lines


def _dispatcher() -> list[str]:
    lines = [
        "",
        "",
        "@njit(**EXACT_JIT)",
        "def run(",
        "    kind, want_policy, dense_p, slot_p, weight_p, fixed_p, cost_t, vl, c_lo, j_lo,",
        "    width, discount, scale, temperature, v_out, out_lo, policy, pol_lo,",
        "):  # fmt: skip",
        '    """The kernel of shape ``SHAPES[kind - 1]``, with or without the policy: the',
        "    fixed one when the pattern's slots are ``FIXED_SLOTS`` (``fixed_p``), else the",
        "    sparse one when it has one (``slot_p[0, 0] >= 0``), else the dense one.",
        '    """',
        "    args = (cost_t, vl, c_lo, j_lo, width, discount, scale, temperature, v_out, out_lo)",
        "    sparse = slot_p[0, 0] >= 0",
    ]
    for kind, (n_actions, n_neighbours) in enumerate(SHAPES, start=1):
        name = f"backup_{n_actions}x{n_neighbours}"
        lines += [
            f"    {'if' if kind == 1 else 'elif'} kind == {kind} and fixed_p and want_policy:",
            f"        {name}_sparse_fixed_policy(weight_p, *args, policy, pol_lo)",
            f"    elif kind == {kind} and fixed_p:",
            f"        {name}_sparse_fixed(weight_p, *args)",
            f"    elif kind == {kind} and sparse and want_policy:",
            f"        {name}_sparse_policy(slot_p, weight_p, *args, policy, pol_lo)",
            f"    elif kind == {kind} and sparse:",
            f"        {name}_sparse(slot_p, weight_p, *args)",
            f"    elif kind == {kind} and want_policy:",
            f"        {name}_policy(dense_p, *args, policy, pol_lo)",
            f"    elif kind == {kind}:",
            f"        {name}(dense_p, *args)",
        ]
    lines += [
        "",
        "",
        "@njit(**EXACT_JIT)",
        "def run_direct(",
        "    kind, want_policy, weight_p, cost_t, v_next, neighbours_t, c_lo, width, discount,",
        "    scale, temperature, v_out, out_lo, policy, pol_lo,",
        "):  # fmt: skip",
        '    """The direct fixed kernel of shape ``SHAPES[kind - 1]``, with or without the',
        "    policy: for a run of ``FIXED_SLOTS`` states whose neighbours are runs too (the",
        "    ``m``-th neighbour of state ``c_lo + j`` is ``neighbours_t[m, c_lo] + j``).",
        '    """',
        "    args = (",
        "        weight_p, cost_t, v_next, neighbours_t, c_lo, width, discount, scale,",
        "        temperature, v_out, out_lo,",
        "    )  # fmt: skip",
    ]
    for kind, (n_actions, n_neighbours) in enumerate(SHAPES, start=1):
        name = f"backup_{n_actions}x{n_neighbours}_sparse_fixed_direct"
        lines += [
            f"    {'if' if kind == 1 else 'elif'} kind == {kind} and want_policy:",
            f"        {name}_policy(*args, policy, pol_lo)",
            f"    elif kind == {kind}:",
            f"        {name}(*args)",
        ]
    lines += [
        "",
        "",
        "@njit(**EXACT_JIT)",
        "def run_forward(",
        "    kind, dense_p, policy, p_lo, mass, total_sa_t, step_weight, s_lo, j_lo, width,",
        "    flow, totals,",
        "):  # fmt: skip",
        '    """The forward kernel of shape ``SHAPES[kind - 1]``."""',
        "    args = (",
        "        dense_p, policy, p_lo, mass, total_sa_t, step_weight, s_lo, j_lo, width, flow,",
        "        totals,",
        "    )  # fmt: skip",
    ]
    for kind, (n_actions, n_neighbours) in enumerate(SHAPES, start=1):
        lines += [
            f"    {'if' if kind == 1 else 'elif'} kind == {kind}:",
            f"        forward_{n_actions}x{n_neighbours}(*args)",
        ]
    return lines


def _fixed_literal() -> str:
    """``FIXED_SLOTS`` as ruff formats it."""
    rows = []
    for shape, table in FIXED_SLOTS.items():
        one = f"    {shape!r}: {table!r},"
        if len(one) <= 100:
            rows.append(one)
        else:
            rows += [f"    {shape!r}: ("] + [f"        {row!r}," for row in table] + ["    ),"]
    return "\n".join(["{"] + rows + ["}"])


def render() -> str:
    """The source text of :mod:`maxent_grid._fused`."""
    header = HEADER.format(
        stride=STRIDE, shapes=repr(SHAPES), sparse=SPARSE, fixed=_fixed_literal()
    )
    lines = [header.rstrip("\n")]
    for n_actions, n_neighbours in SHAPES:
        for sparse, fixed, direct in (
            (False, False, False),
            (True, False, False),
            (True, True, False),
            (True, True, True),
        ):
            for policy in (False, True):
                lines.extend(_function(n_actions, n_neighbours, policy, sparse, fixed, direct))
        lines.extend(_forward_function(n_actions, n_neighbours))
    lines.extend(_dispatcher())
    return "\n".join(lines) + "\n"


def main() -> None:
    target = Path(__file__).with_name("_fused.py")
    target.write_text(render())
    sys.stdout.write(f"wrote {target}\n")


if __name__ == "__main__":
    main()
