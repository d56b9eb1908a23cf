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
STRIDE = 4104
#: The shapes ``(n_actions, n_neighbours)`` that have a fused kernel.
SHAPES = ((8, 8), (4, 5))
#: Non-zero weights per action of the sparse kernels.
SPARSE = 3
#: The slot tables of the fixed kernels, by shape.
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


@njit(**EXACT_JIT)
def backup_8x8(dense_p, cost_t, vl, c_lo, j_lo, width, discount, scale, temperature, v_out, out_lo):
    """V_t of the ``width`` states of one run (8 actions, 8 neighbours)."""
    w0_0 = dense_p[0, 0]
    w0_1 = dense_p[0, 1]
    w0_2 = dense_p[0, 2]
    w0_3 = dense_p[0, 3]
    w0_4 = dense_p[0, 4]
    w0_5 = dense_p[0, 5]
    w0_6 = dense_p[0, 6]
    w0_7 = dense_p[0, 7]
    w1_0 = dense_p[1, 0]
    w1_1 = dense_p[1, 1]
    w1_2 = dense_p[1, 2]
    w1_3 = dense_p[1, 3]
    w1_4 = dense_p[1, 4]
    w1_5 = dense_p[1, 5]
    w1_6 = dense_p[1, 6]
    w1_7 = dense_p[1, 7]
    w2_0 = dense_p[2, 0]
    w2_1 = dense_p[2, 1]
    w2_2 = dense_p[2, 2]
    w2_3 = dense_p[2, 3]
    w2_4 = dense_p[2, 4]
    w2_5 = dense_p[2, 5]
    w2_6 = dense_p[2, 6]
    w2_7 = dense_p[2, 7]
    w3_0 = dense_p[3, 0]
    w3_1 = dense_p[3, 1]
    w3_2 = dense_p[3, 2]
    w3_3 = dense_p[3, 3]
    w3_4 = dense_p[3, 4]
    w3_5 = dense_p[3, 5]
    w3_6 = dense_p[3, 6]
    w3_7 = dense_p[3, 7]
    w4_0 = dense_p[4, 0]
    w4_1 = dense_p[4, 1]
    w4_2 = dense_p[4, 2]
    w4_3 = dense_p[4, 3]
    w4_4 = dense_p[4, 4]
    w4_5 = dense_p[4, 5]
    w4_6 = dense_p[4, 6]
    w4_7 = dense_p[4, 7]
    w5_0 = dense_p[5, 0]
    w5_1 = dense_p[5, 1]
    w5_2 = dense_p[5, 2]
    w5_3 = dense_p[5, 3]
    w5_4 = dense_p[5, 4]
    w5_5 = dense_p[5, 5]
    w5_6 = dense_p[5, 6]
    w5_7 = dense_p[5, 7]
    w6_0 = dense_p[6, 0]
    w6_1 = dense_p[6, 1]
    w6_2 = dense_p[6, 2]
    w6_3 = dense_p[6, 3]
    w6_4 = dense_p[6, 4]
    w6_5 = dense_p[6, 5]
    w6_6 = dense_p[6, 6]
    w6_7 = dense_p[6, 7]
    w7_0 = dense_p[7, 0]
    w7_1 = dense_p[7, 1]
    w7_2 = dense_p[7, 2]
    w7_3 = dense_p[7, 3]
    w7_4 = dense_p[7, 4]
    w7_5 = dense_p[7, 5]
    w7_6 = dense_p[7, 6]
    w7_7 = dense_p[7, 7]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    c4 = cost_t[4]
    c5 = cost_t[5]
    c6 = cost_t[6]
    c7 = cost_t[7]
    for j in range(width):
        v0 = load_input(vl, 0 + j_lo + j)
        v1 = load_input(vl, 4104 + j_lo + j)
        v2 = load_input(vl, 8208 + j_lo + j)
        v3 = load_input(vl, 12312 + j_lo + j)
        v4 = load_input(vl, 16416 + j_lo + j)
        v5 = load_input(vl, 20520 + j_lo + j)
        v6 = load_input(vl, 24624 + j_lo + j)
        v7 = load_input(vl, 28728 + j_lo + j)
        q0 = 0.0 + w0_0 * v0
        q0 = q0 + w1_0 * v1
        q0 = q0 + w2_0 * v2
        q0 = q0 + w3_0 * v3
        q0 = q0 + w4_0 * v4
        q0 = q0 + w5_0 * v5
        q0 = q0 + w6_0 * v6
        q0 = q0 + w7_0 * v7
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + w0_1 * v0
        q1 = q1 + w1_1 * v1
        q1 = q1 + w2_1 * v2
        q1 = q1 + w3_1 * v3
        q1 = q1 + w4_1 * v4
        q1 = q1 + w5_1 * v5
        q1 = q1 + w6_1 * v6
        q1 = q1 + w7_1 * v7
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + w0_2 * v0
        q2 = q2 + w1_2 * v1
        q2 = q2 + w2_2 * v2
        q2 = q2 + w3_2 * v3
        q2 = q2 + w4_2 * v4
        q2 = q2 + w5_2 * v5
        q2 = q2 + w6_2 * v6
        q2 = q2 + w7_2 * v7
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + w0_3 * v0
        q3 = q3 + w1_3 * v1
        q3 = q3 + w2_3 * v2
        q3 = q3 + w3_3 * v3
        q3 = q3 + w4_3 * v4
        q3 = q3 + w5_3 * v5
        q3 = q3 + w6_3 * v6
        q3 = q3 + w7_3 * v7
        q3 = q3 * discount + load_input(c3, c_lo + j)
        q4 = 0.0 + w0_4 * v0
        q4 = q4 + w1_4 * v1
        q4 = q4 + w2_4 * v2
        q4 = q4 + w3_4 * v3
        q4 = q4 + w4_4 * v4
        q4 = q4 + w5_4 * v5
        q4 = q4 + w6_4 * v6
        q4 = q4 + w7_4 * v7
        q4 = q4 * discount + load_input(c4, c_lo + j)
        q5 = 0.0 + w0_5 * v0
        q5 = q5 + w1_5 * v1
        q5 = q5 + w2_5 * v2
        q5 = q5 + w3_5 * v3
        q5 = q5 + w4_5 * v4
        q5 = q5 + w5_5 * v5
        q5 = q5 + w6_5 * v6
        q5 = q5 + w7_5 * v7
        q5 = q5 * discount + load_input(c5, c_lo + j)
        q6 = 0.0 + w0_6 * v0
        q6 = q6 + w1_6 * v1
        q6 = q6 + w2_6 * v2
        q6 = q6 + w3_6 * v3
        q6 = q6 + w4_6 * v4
        q6 = q6 + w5_6 * v5
        q6 = q6 + w6_6 * v6
        q6 = q6 + w7_6 * v7
        q6 = q6 * discount + load_input(c6, c_lo + j)
        q7 = 0.0 + w0_7 * v0
        q7 = q7 + w1_7 * v1
        q7 = q7 + w2_7 * v2
        q7 = q7 + w3_7 * v3
        q7 = q7 + w4_7 * v4
        q7 = q7 + w5_7 * v5
        q7 = q7 + w6_7 * v6
        q7 = q7 + w7_7 * v7
        q7 = q7 * discount + load_input(c7, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        low = q4 if q4 < low else low
        low = q5 if q5 < low else low
        low = q6 if q6 < low else low
        low = q7 if q7 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        e4 = exp_nonpositive((q4 - shift) * scale)
        e5 = exp_nonpositive((q5 - shift) * scale)
        e6 = exp_nonpositive((q6 - shift) * scale)
        e7 = exp_nonpositive((q7 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        total = total + e4
        total = total + e5
        total = total + e6
        total = total + e7
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))


@njit(**EXACT_JIT)
def backup_8x8_policy(
    dense_p,
    cost_t,
    vl,
    c_lo,
    j_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
    policy,
    pol_lo,
):
    """V_t and pi_t of the ``width`` states of one run (8 actions, 8 neighbours)."""
    w0_0 = dense_p[0, 0]
    w0_1 = dense_p[0, 1]
    w0_2 = dense_p[0, 2]
    w0_3 = dense_p[0, 3]
    w0_4 = dense_p[0, 4]
    w0_5 = dense_p[0, 5]
    w0_6 = dense_p[0, 6]
    w0_7 = dense_p[0, 7]
    w1_0 = dense_p[1, 0]
    w1_1 = dense_p[1, 1]
    w1_2 = dense_p[1, 2]
    w1_3 = dense_p[1, 3]
    w1_4 = dense_p[1, 4]
    w1_5 = dense_p[1, 5]
    w1_6 = dense_p[1, 6]
    w1_7 = dense_p[1, 7]
    w2_0 = dense_p[2, 0]
    w2_1 = dense_p[2, 1]
    w2_2 = dense_p[2, 2]
    w2_3 = dense_p[2, 3]
    w2_4 = dense_p[2, 4]
    w2_5 = dense_p[2, 5]
    w2_6 = dense_p[2, 6]
    w2_7 = dense_p[2, 7]
    w3_0 = dense_p[3, 0]
    w3_1 = dense_p[3, 1]
    w3_2 = dense_p[3, 2]
    w3_3 = dense_p[3, 3]
    w3_4 = dense_p[3, 4]
    w3_5 = dense_p[3, 5]
    w3_6 = dense_p[3, 6]
    w3_7 = dense_p[3, 7]
    w4_0 = dense_p[4, 0]
    w4_1 = dense_p[4, 1]
    w4_2 = dense_p[4, 2]
    w4_3 = dense_p[4, 3]
    w4_4 = dense_p[4, 4]
    w4_5 = dense_p[4, 5]
    w4_6 = dense_p[4, 6]
    w4_7 = dense_p[4, 7]
    w5_0 = dense_p[5, 0]
    w5_1 = dense_p[5, 1]
    w5_2 = dense_p[5, 2]
    w5_3 = dense_p[5, 3]
    w5_4 = dense_p[5, 4]
    w5_5 = dense_p[5, 5]
    w5_6 = dense_p[5, 6]
    w5_7 = dense_p[5, 7]
    w6_0 = dense_p[6, 0]
    w6_1 = dense_p[6, 1]
    w6_2 = dense_p[6, 2]
    w6_3 = dense_p[6, 3]
    w6_4 = dense_p[6, 4]
    w6_5 = dense_p[6, 5]
    w6_6 = dense_p[6, 6]
    w6_7 = dense_p[6, 7]
    w7_0 = dense_p[7, 0]
    w7_1 = dense_p[7, 1]
    w7_2 = dense_p[7, 2]
    w7_3 = dense_p[7, 3]
    w7_4 = dense_p[7, 4]
    w7_5 = dense_p[7, 5]
    w7_6 = dense_p[7, 6]
    w7_7 = dense_p[7, 7]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    c4 = cost_t[4]
    c5 = cost_t[5]
    c6 = cost_t[6]
    c7 = cost_t[7]
    p0 = policy[0]
    p1 = policy[1]
    p2 = policy[2]
    p3 = policy[3]
    p4 = policy[4]
    p5 = policy[5]
    p6 = policy[6]
    p7 = policy[7]
    for j in range(width):
        v0 = load_input(vl, 0 + j_lo + j)
        v1 = load_input(vl, 4104 + j_lo + j)
        v2 = load_input(vl, 8208 + j_lo + j)
        v3 = load_input(vl, 12312 + j_lo + j)
        v4 = load_input(vl, 16416 + j_lo + j)
        v5 = load_input(vl, 20520 + j_lo + j)
        v6 = load_input(vl, 24624 + j_lo + j)
        v7 = load_input(vl, 28728 + j_lo + j)
        q0 = 0.0 + w0_0 * v0
        q0 = q0 + w1_0 * v1
        q0 = q0 + w2_0 * v2
        q0 = q0 + w3_0 * v3
        q0 = q0 + w4_0 * v4
        q0 = q0 + w5_0 * v5
        q0 = q0 + w6_0 * v6
        q0 = q0 + w7_0 * v7
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + w0_1 * v0
        q1 = q1 + w1_1 * v1
        q1 = q1 + w2_1 * v2
        q1 = q1 + w3_1 * v3
        q1 = q1 + w4_1 * v4
        q1 = q1 + w5_1 * v5
        q1 = q1 + w6_1 * v6
        q1 = q1 + w7_1 * v7
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + w0_2 * v0
        q2 = q2 + w1_2 * v1
        q2 = q2 + w2_2 * v2
        q2 = q2 + w3_2 * v3
        q2 = q2 + w4_2 * v4
        q2 = q2 + w5_2 * v5
        q2 = q2 + w6_2 * v6
        q2 = q2 + w7_2 * v7
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + w0_3 * v0
        q3 = q3 + w1_3 * v1
        q3 = q3 + w2_3 * v2
        q3 = q3 + w3_3 * v3
        q3 = q3 + w4_3 * v4
        q3 = q3 + w5_3 * v5
        q3 = q3 + w6_3 * v6
        q3 = q3 + w7_3 * v7
        q3 = q3 * discount + load_input(c3, c_lo + j)
        q4 = 0.0 + w0_4 * v0
        q4 = q4 + w1_4 * v1
        q4 = q4 + w2_4 * v2
        q4 = q4 + w3_4 * v3
        q4 = q4 + w4_4 * v4
        q4 = q4 + w5_4 * v5
        q4 = q4 + w6_4 * v6
        q4 = q4 + w7_4 * v7
        q4 = q4 * discount + load_input(c4, c_lo + j)
        q5 = 0.0 + w0_5 * v0
        q5 = q5 + w1_5 * v1
        q5 = q5 + w2_5 * v2
        q5 = q5 + w3_5 * v3
        q5 = q5 + w4_5 * v4
        q5 = q5 + w5_5 * v5
        q5 = q5 + w6_5 * v6
        q5 = q5 + w7_5 * v7
        q5 = q5 * discount + load_input(c5, c_lo + j)
        q6 = 0.0 + w0_6 * v0
        q6 = q6 + w1_6 * v1
        q6 = q6 + w2_6 * v2
        q6 = q6 + w3_6 * v3
        q6 = q6 + w4_6 * v4
        q6 = q6 + w5_6 * v5
        q6 = q6 + w6_6 * v6
        q6 = q6 + w7_6 * v7
        q6 = q6 * discount + load_input(c6, c_lo + j)
        q7 = 0.0 + w0_7 * v0
        q7 = q7 + w1_7 * v1
        q7 = q7 + w2_7 * v2
        q7 = q7 + w3_7 * v3
        q7 = q7 + w4_7 * v4
        q7 = q7 + w5_7 * v5
        q7 = q7 + w6_7 * v6
        q7 = q7 + w7_7 * v7
        q7 = q7 * discount + load_input(c7, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        low = q4 if q4 < low else low
        low = q5 if q5 < low else low
        low = q6 if q6 < low else low
        low = q7 if q7 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        e4 = exp_nonpositive((q4 - shift) * scale)
        e5 = exp_nonpositive((q5 - shift) * scale)
        e6 = exp_nonpositive((q6 - shift) * scale)
        e7 = exp_nonpositive((q7 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        total = total + e4
        total = total + e5
        total = total + e6
        total = total + e7
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))
        inverse = 1.0 / total if total > 0.0 else 1.0
        store_output(p0, pol_lo + j, e0 * inverse)
        store_output(p1, pol_lo + j, e1 * inverse)
        store_output(p2, pol_lo + j, e2 * inverse)
        store_output(p3, pol_lo + j, e3 * inverse)
        store_output(p4, pol_lo + j, e4 * inverse)
        store_output(p5, pol_lo + j, e5 * inverse)
        store_output(p6, pol_lo + j, e6 * inverse)
        store_output(p7, pol_lo + j, e7 * inverse)


@njit(**EXACT_JIT)
def backup_8x8_sparse(
    slot_p,
    weight_p,
    cost_t,
    vl,
    c_lo,
    j_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
):
    """V_t of a run, 3 weights per action (8 actions, 8 neighbours)."""
    o0_0 = slot_p[0, 0] * 4104 + j_lo
    u0_0 = weight_p[0, 0]
    o0_1 = slot_p[0, 1] * 4104 + j_lo
    u0_1 = weight_p[0, 1]
    o0_2 = slot_p[0, 2] * 4104 + j_lo
    u0_2 = weight_p[0, 2]
    o1_0 = slot_p[1, 0] * 4104 + j_lo
    u1_0 = weight_p[1, 0]
    o1_1 = slot_p[1, 1] * 4104 + j_lo
    u1_1 = weight_p[1, 1]
    o1_2 = slot_p[1, 2] * 4104 + j_lo
    u1_2 = weight_p[1, 2]
    o2_0 = slot_p[2, 0] * 4104 + j_lo
    u2_0 = weight_p[2, 0]
    o2_1 = slot_p[2, 1] * 4104 + j_lo
    u2_1 = weight_p[2, 1]
    o2_2 = slot_p[2, 2] * 4104 + j_lo
    u2_2 = weight_p[2, 2]
    o3_0 = slot_p[3, 0] * 4104 + j_lo
    u3_0 = weight_p[3, 0]
    o3_1 = slot_p[3, 1] * 4104 + j_lo
    u3_1 = weight_p[3, 1]
    o3_2 = slot_p[3, 2] * 4104 + j_lo
    u3_2 = weight_p[3, 2]
    o4_0 = slot_p[4, 0] * 4104 + j_lo
    u4_0 = weight_p[4, 0]
    o4_1 = slot_p[4, 1] * 4104 + j_lo
    u4_1 = weight_p[4, 1]
    o4_2 = slot_p[4, 2] * 4104 + j_lo
    u4_2 = weight_p[4, 2]
    o5_0 = slot_p[5, 0] * 4104 + j_lo
    u5_0 = weight_p[5, 0]
    o5_1 = slot_p[5, 1] * 4104 + j_lo
    u5_1 = weight_p[5, 1]
    o5_2 = slot_p[5, 2] * 4104 + j_lo
    u5_2 = weight_p[5, 2]
    o6_0 = slot_p[6, 0] * 4104 + j_lo
    u6_0 = weight_p[6, 0]
    o6_1 = slot_p[6, 1] * 4104 + j_lo
    u6_1 = weight_p[6, 1]
    o6_2 = slot_p[6, 2] * 4104 + j_lo
    u6_2 = weight_p[6, 2]
    o7_0 = slot_p[7, 0] * 4104 + j_lo
    u7_0 = weight_p[7, 0]
    o7_1 = slot_p[7, 1] * 4104 + j_lo
    u7_1 = weight_p[7, 1]
    o7_2 = slot_p[7, 2] * 4104 + j_lo
    u7_2 = weight_p[7, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    c4 = cost_t[4]
    c5 = cost_t[5]
    c6 = cost_t[6]
    c7 = cost_t[7]
    for j in range(width):
        q0 = 0.0 + u0_0 * load_input(vl, o0_0 + j)
        q0 = q0 + u0_1 * load_input(vl, o0_1 + j)
        q0 = q0 + u0_2 * load_input(vl, o0_2 + j)
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * load_input(vl, o1_0 + j)
        q1 = q1 + u1_1 * load_input(vl, o1_1 + j)
        q1 = q1 + u1_2 * load_input(vl, o1_2 + j)
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * load_input(vl, o2_0 + j)
        q2 = q2 + u2_1 * load_input(vl, o2_1 + j)
        q2 = q2 + u2_2 * load_input(vl, o2_2 + j)
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * load_input(vl, o3_0 + j)
        q3 = q3 + u3_1 * load_input(vl, o3_1 + j)
        q3 = q3 + u3_2 * load_input(vl, o3_2 + j)
        q3 = q3 * discount + load_input(c3, c_lo + j)
        q4 = 0.0 + u4_0 * load_input(vl, o4_0 + j)
        q4 = q4 + u4_1 * load_input(vl, o4_1 + j)
        q4 = q4 + u4_2 * load_input(vl, o4_2 + j)
        q4 = q4 * discount + load_input(c4, c_lo + j)
        q5 = 0.0 + u5_0 * load_input(vl, o5_0 + j)
        q5 = q5 + u5_1 * load_input(vl, o5_1 + j)
        q5 = q5 + u5_2 * load_input(vl, o5_2 + j)
        q5 = q5 * discount + load_input(c5, c_lo + j)
        q6 = 0.0 + u6_0 * load_input(vl, o6_0 + j)
        q6 = q6 + u6_1 * load_input(vl, o6_1 + j)
        q6 = q6 + u6_2 * load_input(vl, o6_2 + j)
        q6 = q6 * discount + load_input(c6, c_lo + j)
        q7 = 0.0 + u7_0 * load_input(vl, o7_0 + j)
        q7 = q7 + u7_1 * load_input(vl, o7_1 + j)
        q7 = q7 + u7_2 * load_input(vl, o7_2 + j)
        q7 = q7 * discount + load_input(c7, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        low = q4 if q4 < low else low
        low = q5 if q5 < low else low
        low = q6 if q6 < low else low
        low = q7 if q7 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        e4 = exp_nonpositive((q4 - shift) * scale)
        e5 = exp_nonpositive((q5 - shift) * scale)
        e6 = exp_nonpositive((q6 - shift) * scale)
        e7 = exp_nonpositive((q7 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        total = total + e4
        total = total + e5
        total = total + e6
        total = total + e7
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))


@njit(**EXACT_JIT)
def backup_8x8_sparse_policy(
    slot_p,
    weight_p,
    cost_t,
    vl,
    c_lo,
    j_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
    policy,
    pol_lo,
):
    """V_t and pi_t of a run, 3 weights per action (8 actions, 8 neighbours)."""
    o0_0 = slot_p[0, 0] * 4104 + j_lo
    u0_0 = weight_p[0, 0]
    o0_1 = slot_p[0, 1] * 4104 + j_lo
    u0_1 = weight_p[0, 1]
    o0_2 = slot_p[0, 2] * 4104 + j_lo
    u0_2 = weight_p[0, 2]
    o1_0 = slot_p[1, 0] * 4104 + j_lo
    u1_0 = weight_p[1, 0]
    o1_1 = slot_p[1, 1] * 4104 + j_lo
    u1_1 = weight_p[1, 1]
    o1_2 = slot_p[1, 2] * 4104 + j_lo
    u1_2 = weight_p[1, 2]
    o2_0 = slot_p[2, 0] * 4104 + j_lo
    u2_0 = weight_p[2, 0]
    o2_1 = slot_p[2, 1] * 4104 + j_lo
    u2_1 = weight_p[2, 1]
    o2_2 = slot_p[2, 2] * 4104 + j_lo
    u2_2 = weight_p[2, 2]
    o3_0 = slot_p[3, 0] * 4104 + j_lo
    u3_0 = weight_p[3, 0]
    o3_1 = slot_p[3, 1] * 4104 + j_lo
    u3_1 = weight_p[3, 1]
    o3_2 = slot_p[3, 2] * 4104 + j_lo
    u3_2 = weight_p[3, 2]
    o4_0 = slot_p[4, 0] * 4104 + j_lo
    u4_0 = weight_p[4, 0]
    o4_1 = slot_p[4, 1] * 4104 + j_lo
    u4_1 = weight_p[4, 1]
    o4_2 = slot_p[4, 2] * 4104 + j_lo
    u4_2 = weight_p[4, 2]
    o5_0 = slot_p[5, 0] * 4104 + j_lo
    u5_0 = weight_p[5, 0]
    o5_1 = slot_p[5, 1] * 4104 + j_lo
    u5_1 = weight_p[5, 1]
    o5_2 = slot_p[5, 2] * 4104 + j_lo
    u5_2 = weight_p[5, 2]
    o6_0 = slot_p[6, 0] * 4104 + j_lo
    u6_0 = weight_p[6, 0]
    o6_1 = slot_p[6, 1] * 4104 + j_lo
    u6_1 = weight_p[6, 1]
    o6_2 = slot_p[6, 2] * 4104 + j_lo
    u6_2 = weight_p[6, 2]
    o7_0 = slot_p[7, 0] * 4104 + j_lo
    u7_0 = weight_p[7, 0]
    o7_1 = slot_p[7, 1] * 4104 + j_lo
    u7_1 = weight_p[7, 1]
    o7_2 = slot_p[7, 2] * 4104 + j_lo
    u7_2 = weight_p[7, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    c4 = cost_t[4]
    c5 = cost_t[5]
    c6 = cost_t[6]
    c7 = cost_t[7]
    p0 = policy[0]
    p1 = policy[1]
    p2 = policy[2]
    p3 = policy[3]
    p4 = policy[4]
    p5 = policy[5]
    p6 = policy[6]
    p7 = policy[7]
    for j in range(width):
        q0 = 0.0 + u0_0 * load_input(vl, o0_0 + j)
        q0 = q0 + u0_1 * load_input(vl, o0_1 + j)
        q0 = q0 + u0_2 * load_input(vl, o0_2 + j)
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * load_input(vl, o1_0 + j)
        q1 = q1 + u1_1 * load_input(vl, o1_1 + j)
        q1 = q1 + u1_2 * load_input(vl, o1_2 + j)
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * load_input(vl, o2_0 + j)
        q2 = q2 + u2_1 * load_input(vl, o2_1 + j)
        q2 = q2 + u2_2 * load_input(vl, o2_2 + j)
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * load_input(vl, o3_0 + j)
        q3 = q3 + u3_1 * load_input(vl, o3_1 + j)
        q3 = q3 + u3_2 * load_input(vl, o3_2 + j)
        q3 = q3 * discount + load_input(c3, c_lo + j)
        q4 = 0.0 + u4_0 * load_input(vl, o4_0 + j)
        q4 = q4 + u4_1 * load_input(vl, o4_1 + j)
        q4 = q4 + u4_2 * load_input(vl, o4_2 + j)
        q4 = q4 * discount + load_input(c4, c_lo + j)
        q5 = 0.0 + u5_0 * load_input(vl, o5_0 + j)
        q5 = q5 + u5_1 * load_input(vl, o5_1 + j)
        q5 = q5 + u5_2 * load_input(vl, o5_2 + j)
        q5 = q5 * discount + load_input(c5, c_lo + j)
        q6 = 0.0 + u6_0 * load_input(vl, o6_0 + j)
        q6 = q6 + u6_1 * load_input(vl, o6_1 + j)
        q6 = q6 + u6_2 * load_input(vl, o6_2 + j)
        q6 = q6 * discount + load_input(c6, c_lo + j)
        q7 = 0.0 + u7_0 * load_input(vl, o7_0 + j)
        q7 = q7 + u7_1 * load_input(vl, o7_1 + j)
        q7 = q7 + u7_2 * load_input(vl, o7_2 + j)
        q7 = q7 * discount + load_input(c7, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        low = q4 if q4 < low else low
        low = q5 if q5 < low else low
        low = q6 if q6 < low else low
        low = q7 if q7 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        e4 = exp_nonpositive((q4 - shift) * scale)
        e5 = exp_nonpositive((q5 - shift) * scale)
        e6 = exp_nonpositive((q6 - shift) * scale)
        e7 = exp_nonpositive((q7 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        total = total + e4
        total = total + e5
        total = total + e6
        total = total + e7
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))
        inverse = 1.0 / total if total > 0.0 else 1.0
        store_output(p0, pol_lo + j, e0 * inverse)
        store_output(p1, pol_lo + j, e1 * inverse)
        store_output(p2, pol_lo + j, e2 * inverse)
        store_output(p3, pol_lo + j, e3 * inverse)
        store_output(p4, pol_lo + j, e4 * inverse)
        store_output(p5, pol_lo + j, e5 * inverse)
        store_output(p6, pol_lo + j, e6 * inverse)
        store_output(p7, pol_lo + j, e7 * inverse)


@njit(**EXACT_JIT)
def backup_8x8_sparse_fixed(
    weight_p,
    cost_t,
    vl,
    c_lo,
    j_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
):
    """V_t of a run in the slots FIXED_SLOTS (8 actions, 8 neighbours)."""
    u0_0 = weight_p[0, 0]
    u0_1 = weight_p[0, 1]
    u0_2 = weight_p[0, 2]
    u1_0 = weight_p[1, 0]
    u1_1 = weight_p[1, 1]
    u1_2 = weight_p[1, 2]
    u2_0 = weight_p[2, 0]
    u2_1 = weight_p[2, 1]
    u2_2 = weight_p[2, 2]
    u3_0 = weight_p[3, 0]
    u3_1 = weight_p[3, 1]
    u3_2 = weight_p[3, 2]
    u4_0 = weight_p[4, 0]
    u4_1 = weight_p[4, 1]
    u4_2 = weight_p[4, 2]
    u5_0 = weight_p[5, 0]
    u5_1 = weight_p[5, 1]
    u5_2 = weight_p[5, 2]
    u6_0 = weight_p[6, 0]
    u6_1 = weight_p[6, 1]
    u6_2 = weight_p[6, 2]
    u7_0 = weight_p[7, 0]
    u7_1 = weight_p[7, 1]
    u7_2 = weight_p[7, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    c4 = cost_t[4]
    c5 = cost_t[5]
    c6 = cost_t[6]
    c7 = cost_t[7]
    for j in range(width):
        v0 = load_input(vl, 0 + j_lo + j)
        v1 = load_input(vl, 4104 + j_lo + j)
        v2 = load_input(vl, 8208 + j_lo + j)
        v3 = load_input(vl, 12312 + j_lo + j)
        v4 = load_input(vl, 16416 + j_lo + j)
        v5 = load_input(vl, 20520 + j_lo + j)
        v6 = load_input(vl, 24624 + j_lo + j)
        v7 = load_input(vl, 28728 + j_lo + j)
        q0 = 0.0 + u0_0 * v0
        q0 = q0 + u0_1 * v1
        q0 = q0 + u0_2 * v2
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * v1
        q1 = q1 + u1_1 * v2
        q1 = q1 + u1_2 * v4
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * v2
        q2 = q2 + u2_1 * v4
        q2 = q2 + u2_2 * v7
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * v4
        q3 = q3 + u3_1 * v6
        q3 = q3 + u3_2 * v7
        q3 = q3 * discount + load_input(c3, c_lo + j)
        q4 = 0.0 + u4_0 * v5
        q4 = q4 + u4_1 * v6
        q4 = q4 + u4_2 * v7
        q4 = q4 * discount + load_input(c4, c_lo + j)
        q5 = 0.0 + u5_0 * v3
        q5 = q5 + u5_1 * v5
        q5 = q5 + u5_2 * v6
        q5 = q5 * discount + load_input(c5, c_lo + j)
        q6 = 0.0 + u6_0 * v0
        q6 = q6 + u6_1 * v3
        q6 = q6 + u6_2 * v5
        q6 = q6 * discount + load_input(c6, c_lo + j)
        q7 = 0.0 + u7_0 * v0
        q7 = q7 + u7_1 * v1
        q7 = q7 + u7_2 * v3
        q7 = q7 * discount + load_input(c7, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        low = q4 if q4 < low else low
        low = q5 if q5 < low else low
        low = q6 if q6 < low else low
        low = q7 if q7 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        e4 = exp_nonpositive((q4 - shift) * scale)
        e5 = exp_nonpositive((q5 - shift) * scale)
        e6 = exp_nonpositive((q6 - shift) * scale)
        e7 = exp_nonpositive((q7 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        total = total + e4
        total = total + e5
        total = total + e6
        total = total + e7
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))


@njit(**EXACT_JIT)
def backup_8x8_sparse_fixed_policy(
    weight_p,
    cost_t,
    vl,
    c_lo,
    j_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
    policy,
    pol_lo,
):
    """V_t and pi_t of a run in the slots FIXED_SLOTS (8 actions, 8 neighbours)."""
    u0_0 = weight_p[0, 0]
    u0_1 = weight_p[0, 1]
    u0_2 = weight_p[0, 2]
    u1_0 = weight_p[1, 0]
    u1_1 = weight_p[1, 1]
    u1_2 = weight_p[1, 2]
    u2_0 = weight_p[2, 0]
    u2_1 = weight_p[2, 1]
    u2_2 = weight_p[2, 2]
    u3_0 = weight_p[3, 0]
    u3_1 = weight_p[3, 1]
    u3_2 = weight_p[3, 2]
    u4_0 = weight_p[4, 0]
    u4_1 = weight_p[4, 1]
    u4_2 = weight_p[4, 2]
    u5_0 = weight_p[5, 0]
    u5_1 = weight_p[5, 1]
    u5_2 = weight_p[5, 2]
    u6_0 = weight_p[6, 0]
    u6_1 = weight_p[6, 1]
    u6_2 = weight_p[6, 2]
    u7_0 = weight_p[7, 0]
    u7_1 = weight_p[7, 1]
    u7_2 = weight_p[7, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    c4 = cost_t[4]
    c5 = cost_t[5]
    c6 = cost_t[6]
    c7 = cost_t[7]
    p0 = policy[0]
    p1 = policy[1]
    p2 = policy[2]
    p3 = policy[3]
    p4 = policy[4]
    p5 = policy[5]
    p6 = policy[6]
    p7 = policy[7]
    for j in range(width):
        v0 = load_input(vl, 0 + j_lo + j)
        v1 = load_input(vl, 4104 + j_lo + j)
        v2 = load_input(vl, 8208 + j_lo + j)
        v3 = load_input(vl, 12312 + j_lo + j)
        v4 = load_input(vl, 16416 + j_lo + j)
        v5 = load_input(vl, 20520 + j_lo + j)
        v6 = load_input(vl, 24624 + j_lo + j)
        v7 = load_input(vl, 28728 + j_lo + j)
        q0 = 0.0 + u0_0 * v0
        q0 = q0 + u0_1 * v1
        q0 = q0 + u0_2 * v2
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * v1
        q1 = q1 + u1_1 * v2
        q1 = q1 + u1_2 * v4
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * v2
        q2 = q2 + u2_1 * v4
        q2 = q2 + u2_2 * v7
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * v4
        q3 = q3 + u3_1 * v6
        q3 = q3 + u3_2 * v7
        q3 = q3 * discount + load_input(c3, c_lo + j)
        q4 = 0.0 + u4_0 * v5
        q4 = q4 + u4_1 * v6
        q4 = q4 + u4_2 * v7
        q4 = q4 * discount + load_input(c4, c_lo + j)
        q5 = 0.0 + u5_0 * v3
        q5 = q5 + u5_1 * v5
        q5 = q5 + u5_2 * v6
        q5 = q5 * discount + load_input(c5, c_lo + j)
        q6 = 0.0 + u6_0 * v0
        q6 = q6 + u6_1 * v3
        q6 = q6 + u6_2 * v5
        q6 = q6 * discount + load_input(c6, c_lo + j)
        q7 = 0.0 + u7_0 * v0
        q7 = q7 + u7_1 * v1
        q7 = q7 + u7_2 * v3
        q7 = q7 * discount + load_input(c7, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        low = q4 if q4 < low else low
        low = q5 if q5 < low else low
        low = q6 if q6 < low else low
        low = q7 if q7 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        e4 = exp_nonpositive((q4 - shift) * scale)
        e5 = exp_nonpositive((q5 - shift) * scale)
        e6 = exp_nonpositive((q6 - shift) * scale)
        e7 = exp_nonpositive((q7 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        total = total + e4
        total = total + e5
        total = total + e6
        total = total + e7
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))
        inverse = 1.0 / total if total > 0.0 else 1.0
        store_output(p0, pol_lo + j, e0 * inverse)
        store_output(p1, pol_lo + j, e1 * inverse)
        store_output(p2, pol_lo + j, e2 * inverse)
        store_output(p3, pol_lo + j, e3 * inverse)
        store_output(p4, pol_lo + j, e4 * inverse)
        store_output(p5, pol_lo + j, e5 * inverse)
        store_output(p6, pol_lo + j, e6 * inverse)
        store_output(p7, pol_lo + j, e7 * inverse)


@njit(**EXACT_JIT)
def backup_8x8_sparse_fixed_direct(
    weight_p,
    cost_t,
    v_next,
    neighbours_t,
    c_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
):
    """V_t of a run in FIXED_SLOTS with runs of neighbours (8 actions, 8 neighbours)."""
    o0 = np.int64(neighbours_t[0, c_lo])
    o1 = np.int64(neighbours_t[1, c_lo])
    o2 = np.int64(neighbours_t[2, c_lo])
    o3 = np.int64(neighbours_t[3, c_lo])
    o4 = np.int64(neighbours_t[4, c_lo])
    o5 = np.int64(neighbours_t[5, c_lo])
    o6 = np.int64(neighbours_t[6, c_lo])
    o7 = np.int64(neighbours_t[7, c_lo])
    u0_0 = weight_p[0, 0]
    u0_1 = weight_p[0, 1]
    u0_2 = weight_p[0, 2]
    u1_0 = weight_p[1, 0]
    u1_1 = weight_p[1, 1]
    u1_2 = weight_p[1, 2]
    u2_0 = weight_p[2, 0]
    u2_1 = weight_p[2, 1]
    u2_2 = weight_p[2, 2]
    u3_0 = weight_p[3, 0]
    u3_1 = weight_p[3, 1]
    u3_2 = weight_p[3, 2]
    u4_0 = weight_p[4, 0]
    u4_1 = weight_p[4, 1]
    u4_2 = weight_p[4, 2]
    u5_0 = weight_p[5, 0]
    u5_1 = weight_p[5, 1]
    u5_2 = weight_p[5, 2]
    u6_0 = weight_p[6, 0]
    u6_1 = weight_p[6, 1]
    u6_2 = weight_p[6, 2]
    u7_0 = weight_p[7, 0]
    u7_1 = weight_p[7, 1]
    u7_2 = weight_p[7, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    c4 = cost_t[4]
    c5 = cost_t[5]
    c6 = cost_t[6]
    c7 = cost_t[7]
    for j in range(width):
        v0 = load_input(v_next, o0 + j)
        v1 = load_input(v_next, o1 + j)
        v2 = load_input(v_next, o2 + j)
        v3 = load_input(v_next, o3 + j)
        v4 = load_input(v_next, o4 + j)
        v5 = load_input(v_next, o5 + j)
        v6 = load_input(v_next, o6 + j)
        v7 = load_input(v_next, o7 + j)
        q0 = 0.0 + u0_0 * v0
        q0 = q0 + u0_1 * v1
        q0 = q0 + u0_2 * v2
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * v1
        q1 = q1 + u1_1 * v2
        q1 = q1 + u1_2 * v4
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * v2
        q2 = q2 + u2_1 * v4
        q2 = q2 + u2_2 * v7
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * v4
        q3 = q3 + u3_1 * v6
        q3 = q3 + u3_2 * v7
        q3 = q3 * discount + load_input(c3, c_lo + j)
        q4 = 0.0 + u4_0 * v5
        q4 = q4 + u4_1 * v6
        q4 = q4 + u4_2 * v7
        q4 = q4 * discount + load_input(c4, c_lo + j)
        q5 = 0.0 + u5_0 * v3
        q5 = q5 + u5_1 * v5
        q5 = q5 + u5_2 * v6
        q5 = q5 * discount + load_input(c5, c_lo + j)
        q6 = 0.0 + u6_0 * v0
        q6 = q6 + u6_1 * v3
        q6 = q6 + u6_2 * v5
        q6 = q6 * discount + load_input(c6, c_lo + j)
        q7 = 0.0 + u7_0 * v0
        q7 = q7 + u7_1 * v1
        q7 = q7 + u7_2 * v3
        q7 = q7 * discount + load_input(c7, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        low = q4 if q4 < low else low
        low = q5 if q5 < low else low
        low = q6 if q6 < low else low
        low = q7 if q7 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        e4 = exp_nonpositive((q4 - shift) * scale)
        e5 = exp_nonpositive((q5 - shift) * scale)
        e6 = exp_nonpositive((q6 - shift) * scale)
        e7 = exp_nonpositive((q7 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        total = total + e4
        total = total + e5
        total = total + e6
        total = total + e7
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))


@njit(**EXACT_JIT)
def backup_8x8_sparse_fixed_direct_policy(
    weight_p,
    cost_t,
    v_next,
    neighbours_t,
    c_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
    policy,
    pol_lo,
):
    """V_t and pi_t of a run in FIXED_SLOTS with runs of neighbours (8 actions, 8 neighbours)."""
    o0 = np.int64(neighbours_t[0, c_lo])
    o1 = np.int64(neighbours_t[1, c_lo])
    o2 = np.int64(neighbours_t[2, c_lo])
    o3 = np.int64(neighbours_t[3, c_lo])
    o4 = np.int64(neighbours_t[4, c_lo])
    o5 = np.int64(neighbours_t[5, c_lo])
    o6 = np.int64(neighbours_t[6, c_lo])
    o7 = np.int64(neighbours_t[7, c_lo])
    u0_0 = weight_p[0, 0]
    u0_1 = weight_p[0, 1]
    u0_2 = weight_p[0, 2]
    u1_0 = weight_p[1, 0]
    u1_1 = weight_p[1, 1]
    u1_2 = weight_p[1, 2]
    u2_0 = weight_p[2, 0]
    u2_1 = weight_p[2, 1]
    u2_2 = weight_p[2, 2]
    u3_0 = weight_p[3, 0]
    u3_1 = weight_p[3, 1]
    u3_2 = weight_p[3, 2]
    u4_0 = weight_p[4, 0]
    u4_1 = weight_p[4, 1]
    u4_2 = weight_p[4, 2]
    u5_0 = weight_p[5, 0]
    u5_1 = weight_p[5, 1]
    u5_2 = weight_p[5, 2]
    u6_0 = weight_p[6, 0]
    u6_1 = weight_p[6, 1]
    u6_2 = weight_p[6, 2]
    u7_0 = weight_p[7, 0]
    u7_1 = weight_p[7, 1]
    u7_2 = weight_p[7, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    c4 = cost_t[4]
    c5 = cost_t[5]
    c6 = cost_t[6]
    c7 = cost_t[7]
    p0 = policy[0]
    p1 = policy[1]
    p2 = policy[2]
    p3 = policy[3]
    p4 = policy[4]
    p5 = policy[5]
    p6 = policy[6]
    p7 = policy[7]
    for j in range(width):
        v0 = load_input(v_next, o0 + j)
        v1 = load_input(v_next, o1 + j)
        v2 = load_input(v_next, o2 + j)
        v3 = load_input(v_next, o3 + j)
        v4 = load_input(v_next, o4 + j)
        v5 = load_input(v_next, o5 + j)
        v6 = load_input(v_next, o6 + j)
        v7 = load_input(v_next, o7 + j)
        q0 = 0.0 + u0_0 * v0
        q0 = q0 + u0_1 * v1
        q0 = q0 + u0_2 * v2
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * v1
        q1 = q1 + u1_1 * v2
        q1 = q1 + u1_2 * v4
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * v2
        q2 = q2 + u2_1 * v4
        q2 = q2 + u2_2 * v7
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * v4
        q3 = q3 + u3_1 * v6
        q3 = q3 + u3_2 * v7
        q3 = q3 * discount + load_input(c3, c_lo + j)
        q4 = 0.0 + u4_0 * v5
        q4 = q4 + u4_1 * v6
        q4 = q4 + u4_2 * v7
        q4 = q4 * discount + load_input(c4, c_lo + j)
        q5 = 0.0 + u5_0 * v3
        q5 = q5 + u5_1 * v5
        q5 = q5 + u5_2 * v6
        q5 = q5 * discount + load_input(c5, c_lo + j)
        q6 = 0.0 + u6_0 * v0
        q6 = q6 + u6_1 * v3
        q6 = q6 + u6_2 * v5
        q6 = q6 * discount + load_input(c6, c_lo + j)
        q7 = 0.0 + u7_0 * v0
        q7 = q7 + u7_1 * v1
        q7 = q7 + u7_2 * v3
        q7 = q7 * discount + load_input(c7, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        low = q4 if q4 < low else low
        low = q5 if q5 < low else low
        low = q6 if q6 < low else low
        low = q7 if q7 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        e4 = exp_nonpositive((q4 - shift) * scale)
        e5 = exp_nonpositive((q5 - shift) * scale)
        e6 = exp_nonpositive((q6 - shift) * scale)
        e7 = exp_nonpositive((q7 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        total = total + e4
        total = total + e5
        total = total + e6
        total = total + e7
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))
        inverse = 1.0 / total if total > 0.0 else 1.0
        store_output(p0, pol_lo + j, e0 * inverse)
        store_output(p1, pol_lo + j, e1 * inverse)
        store_output(p2, pol_lo + j, e2 * inverse)
        store_output(p3, pol_lo + j, e3 * inverse)
        store_output(p4, pol_lo + j, e4 * inverse)
        store_output(p5, pol_lo + j, e5 * inverse)
        store_output(p6, pol_lo + j, e6 * inverse)
        store_output(p7, pol_lo + j, e7 * inverse)


@njit(**EXACT_JIT)
def forward_8x8(
    dense_p,
    policy,
    p_lo,
    mass,
    total_sa_t,
    step_weight,
    s_lo,
    j_lo,
    width,
    flow,
    totals,
):
    """rho_t, its sum into total_sa and its flow by neighbour (8 actions, 8 neighbours)."""
    w0_0 = dense_p[0, 0]
    w0_1 = dense_p[0, 1]
    w0_2 = dense_p[0, 2]
    w0_3 = dense_p[0, 3]
    w0_4 = dense_p[0, 4]
    w0_5 = dense_p[0, 5]
    w0_6 = dense_p[0, 6]
    w0_7 = dense_p[0, 7]
    w1_0 = dense_p[1, 0]
    w1_1 = dense_p[1, 1]
    w1_2 = dense_p[1, 2]
    w1_3 = dense_p[1, 3]
    w1_4 = dense_p[1, 4]
    w1_5 = dense_p[1, 5]
    w1_6 = dense_p[1, 6]
    w1_7 = dense_p[1, 7]
    w2_0 = dense_p[2, 0]
    w2_1 = dense_p[2, 1]
    w2_2 = dense_p[2, 2]
    w2_3 = dense_p[2, 3]
    w2_4 = dense_p[2, 4]
    w2_5 = dense_p[2, 5]
    w2_6 = dense_p[2, 6]
    w2_7 = dense_p[2, 7]
    w3_0 = dense_p[3, 0]
    w3_1 = dense_p[3, 1]
    w3_2 = dense_p[3, 2]
    w3_3 = dense_p[3, 3]
    w3_4 = dense_p[3, 4]
    w3_5 = dense_p[3, 5]
    w3_6 = dense_p[3, 6]
    w3_7 = dense_p[3, 7]
    w4_0 = dense_p[4, 0]
    w4_1 = dense_p[4, 1]
    w4_2 = dense_p[4, 2]
    w4_3 = dense_p[4, 3]
    w4_4 = dense_p[4, 4]
    w4_5 = dense_p[4, 5]
    w4_6 = dense_p[4, 6]
    w4_7 = dense_p[4, 7]
    w5_0 = dense_p[5, 0]
    w5_1 = dense_p[5, 1]
    w5_2 = dense_p[5, 2]
    w5_3 = dense_p[5, 3]
    w5_4 = dense_p[5, 4]
    w5_5 = dense_p[5, 5]
    w5_6 = dense_p[5, 6]
    w5_7 = dense_p[5, 7]
    w6_0 = dense_p[6, 0]
    w6_1 = dense_p[6, 1]
    w6_2 = dense_p[6, 2]
    w6_3 = dense_p[6, 3]
    w6_4 = dense_p[6, 4]
    w6_5 = dense_p[6, 5]
    w6_6 = dense_p[6, 6]
    w6_7 = dense_p[6, 7]
    w7_0 = dense_p[7, 0]
    w7_1 = dense_p[7, 1]
    w7_2 = dense_p[7, 2]
    w7_3 = dense_p[7, 3]
    w7_4 = dense_p[7, 4]
    w7_5 = dense_p[7, 5]
    w7_6 = dense_p[7, 6]
    w7_7 = dense_p[7, 7]
    p0 = policy[0]
    t0 = total_sa_t[0]
    p1 = policy[1]
    t1 = total_sa_t[1]
    p2 = policy[2]
    t2 = total_sa_t[2]
    p3 = policy[3]
    t3 = total_sa_t[3]
    p4 = policy[4]
    t4 = total_sa_t[4]
    p5 = policy[5]
    t5 = total_sa_t[5]
    p6 = policy[6]
    t6 = total_sa_t[6]
    p7 = policy[7]
    t7 = total_sa_t[7]
    for j in range(width):
        d = load_input(mass, j_lo + j)
        s = s_lo + j
        pi0 = load_input(p0, p_lo + j)
        pi1 = load_input(p1, p_lo + j)
        pi2 = load_input(p2, p_lo + j)
        pi3 = load_input(p3, p_lo + j)
        pi4 = load_input(p4, p_lo + j)
        pi5 = load_input(p5, p_lo + j)
        pi6 = load_input(p6, p_lo + j)
        pi7 = load_input(p7, p_lo + j)
        row = 0.0 + pi0
        row = row + pi1
        row = row + pi2
        row = row + pi3
        row = row + pi4
        row = row + pi5
        row = row + pi6
        row = row + pi7
        store_output(totals, j_lo + j, row)
        r0 = d * pi0
        store_accumulator(t0, s, fma(step_weight, r0, load_accumulator(t0, s)))
        r1 = d * pi1
        store_accumulator(t1, s, fma(step_weight, r1, load_accumulator(t1, s)))
        r2 = d * pi2
        store_accumulator(t2, s, fma(step_weight, r2, load_accumulator(t2, s)))
        r3 = d * pi3
        store_accumulator(t3, s, fma(step_weight, r3, load_accumulator(t3, s)))
        r4 = d * pi4
        store_accumulator(t4, s, fma(step_weight, r4, load_accumulator(t4, s)))
        r5 = d * pi5
        store_accumulator(t5, s, fma(step_weight, r5, load_accumulator(t5, s)))
        r6 = d * pi6
        store_accumulator(t6, s, fma(step_weight, r6, load_accumulator(t6, s)))
        r7 = d * pi7
        store_accumulator(t7, s, fma(step_weight, r7, load_accumulator(t7, s)))
        f0 = fma(w0_0, r0, 0.0)
        f0 = fma(w0_1, r1, f0)
        f0 = fma(w0_2, r2, f0)
        f0 = fma(w0_3, r3, f0)
        f0 = fma(w0_4, r4, f0)
        f0 = fma(w0_5, r5, f0)
        f0 = fma(w0_6, r6, f0)
        f0 = fma(w0_7, r7, f0)
        store_output(flow, 0 + j_lo + j, f0)
        f1 = fma(w1_0, r0, 0.0)
        f1 = fma(w1_1, r1, f1)
        f1 = fma(w1_2, r2, f1)
        f1 = fma(w1_3, r3, f1)
        f1 = fma(w1_4, r4, f1)
        f1 = fma(w1_5, r5, f1)
        f1 = fma(w1_6, r6, f1)
        f1 = fma(w1_7, r7, f1)
        store_output(flow, 4104 + j_lo + j, f1)
        f2 = fma(w2_0, r0, 0.0)
        f2 = fma(w2_1, r1, f2)
        f2 = fma(w2_2, r2, f2)
        f2 = fma(w2_3, r3, f2)
        f2 = fma(w2_4, r4, f2)
        f2 = fma(w2_5, r5, f2)
        f2 = fma(w2_6, r6, f2)
        f2 = fma(w2_7, r7, f2)
        store_output(flow, 8208 + j_lo + j, f2)
        f3 = fma(w3_0, r0, 0.0)
        f3 = fma(w3_1, r1, f3)
        f3 = fma(w3_2, r2, f3)
        f3 = fma(w3_3, r3, f3)
        f3 = fma(w3_4, r4, f3)
        f3 = fma(w3_5, r5, f3)
        f3 = fma(w3_6, r6, f3)
        f3 = fma(w3_7, r7, f3)
        store_output(flow, 12312 + j_lo + j, f3)
        f4 = fma(w4_0, r0, 0.0)
        f4 = fma(w4_1, r1, f4)
        f4 = fma(w4_2, r2, f4)
        f4 = fma(w4_3, r3, f4)
        f4 = fma(w4_4, r4, f4)
        f4 = fma(w4_5, r5, f4)
        f4 = fma(w4_6, r6, f4)
        f4 = fma(w4_7, r7, f4)
        store_output(flow, 16416 + j_lo + j, f4)
        f5 = fma(w5_0, r0, 0.0)
        f5 = fma(w5_1, r1, f5)
        f5 = fma(w5_2, r2, f5)
        f5 = fma(w5_3, r3, f5)
        f5 = fma(w5_4, r4, f5)
        f5 = fma(w5_5, r5, f5)
        f5 = fma(w5_6, r6, f5)
        f5 = fma(w5_7, r7, f5)
        store_output(flow, 20520 + j_lo + j, f5)
        f6 = fma(w6_0, r0, 0.0)
        f6 = fma(w6_1, r1, f6)
        f6 = fma(w6_2, r2, f6)
        f6 = fma(w6_3, r3, f6)
        f6 = fma(w6_4, r4, f6)
        f6 = fma(w6_5, r5, f6)
        f6 = fma(w6_6, r6, f6)
        f6 = fma(w6_7, r7, f6)
        store_output(flow, 24624 + j_lo + j, f6)
        f7 = fma(w7_0, r0, 0.0)
        f7 = fma(w7_1, r1, f7)
        f7 = fma(w7_2, r2, f7)
        f7 = fma(w7_3, r3, f7)
        f7 = fma(w7_4, r4, f7)
        f7 = fma(w7_5, r5, f7)
        f7 = fma(w7_6, r6, f7)
        f7 = fma(w7_7, r7, f7)
        store_output(flow, 28728 + j_lo + j, f7)


@njit(**EXACT_JIT)
def backup_4x5(dense_p, cost_t, vl, c_lo, j_lo, width, discount, scale, temperature, v_out, out_lo):
    """V_t of the ``width`` states of one run (4 actions, 5 neighbours)."""
    w0_0 = dense_p[0, 0]
    w0_1 = dense_p[0, 1]
    w0_2 = dense_p[0, 2]
    w0_3 = dense_p[0, 3]
    w1_0 = dense_p[1, 0]
    w1_1 = dense_p[1, 1]
    w1_2 = dense_p[1, 2]
    w1_3 = dense_p[1, 3]
    w2_0 = dense_p[2, 0]
    w2_1 = dense_p[2, 1]
    w2_2 = dense_p[2, 2]
    w2_3 = dense_p[2, 3]
    w3_0 = dense_p[3, 0]
    w3_1 = dense_p[3, 1]
    w3_2 = dense_p[3, 2]
    w3_3 = dense_p[3, 3]
    w4_0 = dense_p[4, 0]
    w4_1 = dense_p[4, 1]
    w4_2 = dense_p[4, 2]
    w4_3 = dense_p[4, 3]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    for j in range(width):
        v0 = load_input(vl, 0 + j_lo + j)
        v1 = load_input(vl, 4104 + j_lo + j)
        v2 = load_input(vl, 8208 + j_lo + j)
        v3 = load_input(vl, 12312 + j_lo + j)
        v4 = load_input(vl, 16416 + j_lo + j)
        q0 = 0.0 + w0_0 * v0
        q0 = q0 + w1_0 * v1
        q0 = q0 + w2_0 * v2
        q0 = q0 + w3_0 * v3
        q0 = q0 + w4_0 * v4
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + w0_1 * v0
        q1 = q1 + w1_1 * v1
        q1 = q1 + w2_1 * v2
        q1 = q1 + w3_1 * v3
        q1 = q1 + w4_1 * v4
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + w0_2 * v0
        q2 = q2 + w1_2 * v1
        q2 = q2 + w2_2 * v2
        q2 = q2 + w3_2 * v3
        q2 = q2 + w4_2 * v4
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + w0_3 * v0
        q3 = q3 + w1_3 * v1
        q3 = q3 + w2_3 * v2
        q3 = q3 + w3_3 * v3
        q3 = q3 + w4_3 * v4
        q3 = q3 * discount + load_input(c3, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))


@njit(**EXACT_JIT)
def backup_4x5_policy(
    dense_p,
    cost_t,
    vl,
    c_lo,
    j_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
    policy,
    pol_lo,
):
    """V_t and pi_t of the ``width`` states of one run (4 actions, 5 neighbours)."""
    w0_0 = dense_p[0, 0]
    w0_1 = dense_p[0, 1]
    w0_2 = dense_p[0, 2]
    w0_3 = dense_p[0, 3]
    w1_0 = dense_p[1, 0]
    w1_1 = dense_p[1, 1]
    w1_2 = dense_p[1, 2]
    w1_3 = dense_p[1, 3]
    w2_0 = dense_p[2, 0]
    w2_1 = dense_p[2, 1]
    w2_2 = dense_p[2, 2]
    w2_3 = dense_p[2, 3]
    w3_0 = dense_p[3, 0]
    w3_1 = dense_p[3, 1]
    w3_2 = dense_p[3, 2]
    w3_3 = dense_p[3, 3]
    w4_0 = dense_p[4, 0]
    w4_1 = dense_p[4, 1]
    w4_2 = dense_p[4, 2]
    w4_3 = dense_p[4, 3]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    p0 = policy[0]
    p1 = policy[1]
    p2 = policy[2]
    p3 = policy[3]
    for j in range(width):
        v0 = load_input(vl, 0 + j_lo + j)
        v1 = load_input(vl, 4104 + j_lo + j)
        v2 = load_input(vl, 8208 + j_lo + j)
        v3 = load_input(vl, 12312 + j_lo + j)
        v4 = load_input(vl, 16416 + j_lo + j)
        q0 = 0.0 + w0_0 * v0
        q0 = q0 + w1_0 * v1
        q0 = q0 + w2_0 * v2
        q0 = q0 + w3_0 * v3
        q0 = q0 + w4_0 * v4
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + w0_1 * v0
        q1 = q1 + w1_1 * v1
        q1 = q1 + w2_1 * v2
        q1 = q1 + w3_1 * v3
        q1 = q1 + w4_1 * v4
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + w0_2 * v0
        q2 = q2 + w1_2 * v1
        q2 = q2 + w2_2 * v2
        q2 = q2 + w3_2 * v3
        q2 = q2 + w4_2 * v4
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + w0_3 * v0
        q3 = q3 + w1_3 * v1
        q3 = q3 + w2_3 * v2
        q3 = q3 + w3_3 * v3
        q3 = q3 + w4_3 * v4
        q3 = q3 * discount + load_input(c3, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))
        inverse = 1.0 / total if total > 0.0 else 1.0
        store_output(p0, pol_lo + j, e0 * inverse)
        store_output(p1, pol_lo + j, e1 * inverse)
        store_output(p2, pol_lo + j, e2 * inverse)
        store_output(p3, pol_lo + j, e3 * inverse)


@njit(**EXACT_JIT)
def backup_4x5_sparse(
    slot_p,
    weight_p,
    cost_t,
    vl,
    c_lo,
    j_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
):
    """V_t of a run, 3 weights per action (4 actions, 5 neighbours)."""
    o0_0 = slot_p[0, 0] * 4104 + j_lo
    u0_0 = weight_p[0, 0]
    o0_1 = slot_p[0, 1] * 4104 + j_lo
    u0_1 = weight_p[0, 1]
    o0_2 = slot_p[0, 2] * 4104 + j_lo
    u0_2 = weight_p[0, 2]
    o1_0 = slot_p[1, 0] * 4104 + j_lo
    u1_0 = weight_p[1, 0]
    o1_1 = slot_p[1, 1] * 4104 + j_lo
    u1_1 = weight_p[1, 1]
    o1_2 = slot_p[1, 2] * 4104 + j_lo
    u1_2 = weight_p[1, 2]
    o2_0 = slot_p[2, 0] * 4104 + j_lo
    u2_0 = weight_p[2, 0]
    o2_1 = slot_p[2, 1] * 4104 + j_lo
    u2_1 = weight_p[2, 1]
    o2_2 = slot_p[2, 2] * 4104 + j_lo
    u2_2 = weight_p[2, 2]
    o3_0 = slot_p[3, 0] * 4104 + j_lo
    u3_0 = weight_p[3, 0]
    o3_1 = slot_p[3, 1] * 4104 + j_lo
    u3_1 = weight_p[3, 1]
    o3_2 = slot_p[3, 2] * 4104 + j_lo
    u3_2 = weight_p[3, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    for j in range(width):
        q0 = 0.0 + u0_0 * load_input(vl, o0_0 + j)
        q0 = q0 + u0_1 * load_input(vl, o0_1 + j)
        q0 = q0 + u0_2 * load_input(vl, o0_2 + j)
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * load_input(vl, o1_0 + j)
        q1 = q1 + u1_1 * load_input(vl, o1_1 + j)
        q1 = q1 + u1_2 * load_input(vl, o1_2 + j)
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * load_input(vl, o2_0 + j)
        q2 = q2 + u2_1 * load_input(vl, o2_1 + j)
        q2 = q2 + u2_2 * load_input(vl, o2_2 + j)
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * load_input(vl, o3_0 + j)
        q3 = q3 + u3_1 * load_input(vl, o3_1 + j)
        q3 = q3 + u3_2 * load_input(vl, o3_2 + j)
        q3 = q3 * discount + load_input(c3, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))


@njit(**EXACT_JIT)
def backup_4x5_sparse_policy(
    slot_p,
    weight_p,
    cost_t,
    vl,
    c_lo,
    j_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
    policy,
    pol_lo,
):
    """V_t and pi_t of a run, 3 weights per action (4 actions, 5 neighbours)."""
    o0_0 = slot_p[0, 0] * 4104 + j_lo
    u0_0 = weight_p[0, 0]
    o0_1 = slot_p[0, 1] * 4104 + j_lo
    u0_1 = weight_p[0, 1]
    o0_2 = slot_p[0, 2] * 4104 + j_lo
    u0_2 = weight_p[0, 2]
    o1_0 = slot_p[1, 0] * 4104 + j_lo
    u1_0 = weight_p[1, 0]
    o1_1 = slot_p[1, 1] * 4104 + j_lo
    u1_1 = weight_p[1, 1]
    o1_2 = slot_p[1, 2] * 4104 + j_lo
    u1_2 = weight_p[1, 2]
    o2_0 = slot_p[2, 0] * 4104 + j_lo
    u2_0 = weight_p[2, 0]
    o2_1 = slot_p[2, 1] * 4104 + j_lo
    u2_1 = weight_p[2, 1]
    o2_2 = slot_p[2, 2] * 4104 + j_lo
    u2_2 = weight_p[2, 2]
    o3_0 = slot_p[3, 0] * 4104 + j_lo
    u3_0 = weight_p[3, 0]
    o3_1 = slot_p[3, 1] * 4104 + j_lo
    u3_1 = weight_p[3, 1]
    o3_2 = slot_p[3, 2] * 4104 + j_lo
    u3_2 = weight_p[3, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    p0 = policy[0]
    p1 = policy[1]
    p2 = policy[2]
    p3 = policy[3]
    for j in range(width):
        q0 = 0.0 + u0_0 * load_input(vl, o0_0 + j)
        q0 = q0 + u0_1 * load_input(vl, o0_1 + j)
        q0 = q0 + u0_2 * load_input(vl, o0_2 + j)
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * load_input(vl, o1_0 + j)
        q1 = q1 + u1_1 * load_input(vl, o1_1 + j)
        q1 = q1 + u1_2 * load_input(vl, o1_2 + j)
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * load_input(vl, o2_0 + j)
        q2 = q2 + u2_1 * load_input(vl, o2_1 + j)
        q2 = q2 + u2_2 * load_input(vl, o2_2 + j)
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * load_input(vl, o3_0 + j)
        q3 = q3 + u3_1 * load_input(vl, o3_1 + j)
        q3 = q3 + u3_2 * load_input(vl, o3_2 + j)
        q3 = q3 * discount + load_input(c3, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))
        inverse = 1.0 / total if total > 0.0 else 1.0
        store_output(p0, pol_lo + j, e0 * inverse)
        store_output(p1, pol_lo + j, e1 * inverse)
        store_output(p2, pol_lo + j, e2 * inverse)
        store_output(p3, pol_lo + j, e3 * inverse)


@njit(**EXACT_JIT)
def backup_4x5_sparse_fixed(
    weight_p,
    cost_t,
    vl,
    c_lo,
    j_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
):
    """V_t of a run in the slots FIXED_SLOTS (4 actions, 5 neighbours)."""
    u0_0 = weight_p[0, 0]
    u0_1 = weight_p[0, 1]
    u0_2 = weight_p[0, 2]
    u1_0 = weight_p[1, 0]
    u1_1 = weight_p[1, 1]
    u1_2 = weight_p[1, 2]
    u2_0 = weight_p[2, 0]
    u2_1 = weight_p[2, 1]
    u2_2 = weight_p[2, 2]
    u3_0 = weight_p[3, 0]
    u3_1 = weight_p[3, 1]
    u3_2 = weight_p[3, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    for j in range(width):
        v0 = load_input(vl, 0 + j_lo + j)
        v1 = load_input(vl, 4104 + j_lo + j)
        v2 = load_input(vl, 8208 + j_lo + j)
        v3 = load_input(vl, 12312 + j_lo + j)
        q0 = 0.0 + u0_0 * v0
        q0 = q0 + u0_1 * v1
        q0 = q0 + u0_2 * v2
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * v0
        q1 = q1 + u1_1 * v2
        q1 = q1 + u1_2 * v3
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * v1
        q2 = q2 + u2_1 * v2
        q2 = q2 + u2_2 * v3
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * v0
        q3 = q3 + u3_1 * v1
        q3 = q3 + u3_2 * v3
        q3 = q3 * discount + load_input(c3, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))


@njit(**EXACT_JIT)
def backup_4x5_sparse_fixed_policy(
    weight_p,
    cost_t,
    vl,
    c_lo,
    j_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
    policy,
    pol_lo,
):
    """V_t and pi_t of a run in the slots FIXED_SLOTS (4 actions, 5 neighbours)."""
    u0_0 = weight_p[0, 0]
    u0_1 = weight_p[0, 1]
    u0_2 = weight_p[0, 2]
    u1_0 = weight_p[1, 0]
    u1_1 = weight_p[1, 1]
    u1_2 = weight_p[1, 2]
    u2_0 = weight_p[2, 0]
    u2_1 = weight_p[2, 1]
    u2_2 = weight_p[2, 2]
    u3_0 = weight_p[3, 0]
    u3_1 = weight_p[3, 1]
    u3_2 = weight_p[3, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    p0 = policy[0]
    p1 = policy[1]
    p2 = policy[2]
    p3 = policy[3]
    for j in range(width):
        v0 = load_input(vl, 0 + j_lo + j)
        v1 = load_input(vl, 4104 + j_lo + j)
        v2 = load_input(vl, 8208 + j_lo + j)
        v3 = load_input(vl, 12312 + j_lo + j)
        q0 = 0.0 + u0_0 * v0
        q0 = q0 + u0_1 * v1
        q0 = q0 + u0_2 * v2
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * v0
        q1 = q1 + u1_1 * v2
        q1 = q1 + u1_2 * v3
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * v1
        q2 = q2 + u2_1 * v2
        q2 = q2 + u2_2 * v3
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * v0
        q3 = q3 + u3_1 * v1
        q3 = q3 + u3_2 * v3
        q3 = q3 * discount + load_input(c3, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))
        inverse = 1.0 / total if total > 0.0 else 1.0
        store_output(p0, pol_lo + j, e0 * inverse)
        store_output(p1, pol_lo + j, e1 * inverse)
        store_output(p2, pol_lo + j, e2 * inverse)
        store_output(p3, pol_lo + j, e3 * inverse)


@njit(**EXACT_JIT)
def backup_4x5_sparse_fixed_direct(
    weight_p,
    cost_t,
    v_next,
    neighbours_t,
    c_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
):
    """V_t of a run in FIXED_SLOTS with runs of neighbours (4 actions, 5 neighbours)."""
    o0 = np.int64(neighbours_t[0, c_lo])
    o1 = np.int64(neighbours_t[1, c_lo])
    o2 = np.int64(neighbours_t[2, c_lo])
    o3 = np.int64(neighbours_t[3, c_lo])
    u0_0 = weight_p[0, 0]
    u0_1 = weight_p[0, 1]
    u0_2 = weight_p[0, 2]
    u1_0 = weight_p[1, 0]
    u1_1 = weight_p[1, 1]
    u1_2 = weight_p[1, 2]
    u2_0 = weight_p[2, 0]
    u2_1 = weight_p[2, 1]
    u2_2 = weight_p[2, 2]
    u3_0 = weight_p[3, 0]
    u3_1 = weight_p[3, 1]
    u3_2 = weight_p[3, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    for j in range(width):
        v0 = load_input(v_next, o0 + j)
        v1 = load_input(v_next, o1 + j)
        v2 = load_input(v_next, o2 + j)
        v3 = load_input(v_next, o3 + j)
        q0 = 0.0 + u0_0 * v0
        q0 = q0 + u0_1 * v1
        q0 = q0 + u0_2 * v2
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * v0
        q1 = q1 + u1_1 * v2
        q1 = q1 + u1_2 * v3
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * v1
        q2 = q2 + u2_1 * v2
        q2 = q2 + u2_2 * v3
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * v0
        q3 = q3 + u3_1 * v1
        q3 = q3 + u3_2 * v3
        q3 = q3 * discount + load_input(c3, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))


@njit(**EXACT_JIT)
def backup_4x5_sparse_fixed_direct_policy(
    weight_p,
    cost_t,
    v_next,
    neighbours_t,
    c_lo,
    width,
    discount,
    scale,
    temperature,
    v_out,
    out_lo,
    policy,
    pol_lo,
):
    """V_t and pi_t of a run in FIXED_SLOTS with runs of neighbours (4 actions, 5 neighbours)."""
    o0 = np.int64(neighbours_t[0, c_lo])
    o1 = np.int64(neighbours_t[1, c_lo])
    o2 = np.int64(neighbours_t[2, c_lo])
    o3 = np.int64(neighbours_t[3, c_lo])
    u0_0 = weight_p[0, 0]
    u0_1 = weight_p[0, 1]
    u0_2 = weight_p[0, 2]
    u1_0 = weight_p[1, 0]
    u1_1 = weight_p[1, 1]
    u1_2 = weight_p[1, 2]
    u2_0 = weight_p[2, 0]
    u2_1 = weight_p[2, 1]
    u2_2 = weight_p[2, 2]
    u3_0 = weight_p[3, 0]
    u3_1 = weight_p[3, 1]
    u3_2 = weight_p[3, 2]
    c0 = cost_t[0]
    c1 = cost_t[1]
    c2 = cost_t[2]
    c3 = cost_t[3]
    p0 = policy[0]
    p1 = policy[1]
    p2 = policy[2]
    p3 = policy[3]
    for j in range(width):
        v0 = load_input(v_next, o0 + j)
        v1 = load_input(v_next, o1 + j)
        v2 = load_input(v_next, o2 + j)
        v3 = load_input(v_next, o3 + j)
        q0 = 0.0 + u0_0 * v0
        q0 = q0 + u0_1 * v1
        q0 = q0 + u0_2 * v2
        q0 = q0 * discount + load_input(c0, c_lo + j)
        q1 = 0.0 + u1_0 * v0
        q1 = q1 + u1_1 * v2
        q1 = q1 + u1_2 * v3
        q1 = q1 * discount + load_input(c1, c_lo + j)
        q2 = 0.0 + u2_0 * v1
        q2 = q2 + u2_1 * v2
        q2 = q2 + u2_2 * v3
        q2 = q2 * discount + load_input(c2, c_lo + j)
        q3 = 0.0 + u3_0 * v0
        q3 = q3 + u3_1 * v1
        q3 = q3 + u3_2 * v3
        q3 = q3 * discount + load_input(c3, c_lo + j)
        low = q0
        low = q1 if q1 < low else low
        low = q2 if q2 < low else low
        low = q3 if q3 < low else low
        shift = low if low < np.inf else 0.0
        e0 = exp_nonpositive((q0 - shift) * scale)
        e1 = exp_nonpositive((q1 - shift) * scale)
        e2 = exp_nonpositive((q2 - shift) * scale)
        e3 = exp_nonpositive((q3 - shift) * scale)
        total = e0
        total = total + e1
        total = total + e2
        total = total + e3
        store_output(v_out, out_lo + j, softmin_value(shift, temperature, total))
        inverse = 1.0 / total if total > 0.0 else 1.0
        store_output(p0, pol_lo + j, e0 * inverse)
        store_output(p1, pol_lo + j, e1 * inverse)
        store_output(p2, pol_lo + j, e2 * inverse)
        store_output(p3, pol_lo + j, e3 * inverse)


@njit(**EXACT_JIT)
def forward_4x5(
    dense_p,
    policy,
    p_lo,
    mass,
    total_sa_t,
    step_weight,
    s_lo,
    j_lo,
    width,
    flow,
    totals,
):
    """rho_t, its sum into total_sa and its flow by neighbour (4 actions, 5 neighbours)."""
    w0_0 = dense_p[0, 0]
    w0_1 = dense_p[0, 1]
    w0_2 = dense_p[0, 2]
    w0_3 = dense_p[0, 3]
    w1_0 = dense_p[1, 0]
    w1_1 = dense_p[1, 1]
    w1_2 = dense_p[1, 2]
    w1_3 = dense_p[1, 3]
    w2_0 = dense_p[2, 0]
    w2_1 = dense_p[2, 1]
    w2_2 = dense_p[2, 2]
    w2_3 = dense_p[2, 3]
    w3_0 = dense_p[3, 0]
    w3_1 = dense_p[3, 1]
    w3_2 = dense_p[3, 2]
    w3_3 = dense_p[3, 3]
    w4_0 = dense_p[4, 0]
    w4_1 = dense_p[4, 1]
    w4_2 = dense_p[4, 2]
    w4_3 = dense_p[4, 3]
    p0 = policy[0]
    t0 = total_sa_t[0]
    p1 = policy[1]
    t1 = total_sa_t[1]
    p2 = policy[2]
    t2 = total_sa_t[2]
    p3 = policy[3]
    t3 = total_sa_t[3]
    for j in range(width):
        d = load_input(mass, j_lo + j)
        s = s_lo + j
        pi0 = load_input(p0, p_lo + j)
        pi1 = load_input(p1, p_lo + j)
        pi2 = load_input(p2, p_lo + j)
        pi3 = load_input(p3, p_lo + j)
        row = 0.0 + pi0
        row = row + pi1
        row = row + pi2
        row = row + pi3
        store_output(totals, j_lo + j, row)
        r0 = d * pi0
        store_accumulator(t0, s, fma(step_weight, r0, load_accumulator(t0, s)))
        r1 = d * pi1
        store_accumulator(t1, s, fma(step_weight, r1, load_accumulator(t1, s)))
        r2 = d * pi2
        store_accumulator(t2, s, fma(step_weight, r2, load_accumulator(t2, s)))
        r3 = d * pi3
        store_accumulator(t3, s, fma(step_weight, r3, load_accumulator(t3, s)))
        f0 = fma(w0_0, r0, 0.0)
        f0 = fma(w0_1, r1, f0)
        f0 = fma(w0_2, r2, f0)
        f0 = fma(w0_3, r3, f0)
        store_output(flow, 0 + j_lo + j, f0)
        f1 = fma(w1_0, r0, 0.0)
        f1 = fma(w1_1, r1, f1)
        f1 = fma(w1_2, r2, f1)
        f1 = fma(w1_3, r3, f1)
        store_output(flow, 4104 + j_lo + j, f1)
        f2 = fma(w2_0, r0, 0.0)
        f2 = fma(w2_1, r1, f2)
        f2 = fma(w2_2, r2, f2)
        f2 = fma(w2_3, r3, f2)
        store_output(flow, 8208 + j_lo + j, f2)
        f3 = fma(w3_0, r0, 0.0)
        f3 = fma(w3_1, r1, f3)
        f3 = fma(w3_2, r2, f3)
        f3 = fma(w3_3, r3, f3)
        store_output(flow, 12312 + j_lo + j, f3)
        f4 = fma(w4_0, r0, 0.0)
        f4 = fma(w4_1, r1, f4)
        f4 = fma(w4_2, r2, f4)
        f4 = fma(w4_3, r3, f4)
        store_output(flow, 16416 + j_lo + j, f4)


@njit(**EXACT_JIT)
def run(
    kind, want_policy, dense_p, slot_p, weight_p, fixed_p, cost_t, vl, c_lo, j_lo,
    width, discount, scale, temperature, v_out, out_lo, policy, pol_lo,
):  # fmt: skip
    """The kernel of shape ``SHAPES[kind - 1]``, with or without the policy: the
    fixed one when the pattern's slots are ``FIXED_SLOTS`` (``fixed_p``), else the
    sparse one when it has one (``slot_p[0, 0] >= 0``), else the dense one.
    """
    args = (cost_t, vl, c_lo, j_lo, width, discount, scale, temperature, v_out, out_lo)
    sparse = slot_p[0, 0] >= 0
    if kind == 1 and fixed_p and want_policy:
        backup_8x8_sparse_fixed_policy(weight_p, *args, policy, pol_lo)
    elif kind == 1 and fixed_p:
        backup_8x8_sparse_fixed(weight_p, *args)
    elif kind == 1 and sparse and want_policy:
        backup_8x8_sparse_policy(slot_p, weight_p, *args, policy, pol_lo)
    elif kind == 1 and sparse:
        backup_8x8_sparse(slot_p, weight_p, *args)
    elif kind == 1 and want_policy:
        backup_8x8_policy(dense_p, *args, policy, pol_lo)
    elif kind == 1:
        backup_8x8(dense_p, *args)
    elif kind == 2 and fixed_p and want_policy:
        backup_4x5_sparse_fixed_policy(weight_p, *args, policy, pol_lo)
    elif kind == 2 and fixed_p:
        backup_4x5_sparse_fixed(weight_p, *args)
    elif kind == 2 and sparse and want_policy:
        backup_4x5_sparse_policy(slot_p, weight_p, *args, policy, pol_lo)
    elif kind == 2 and sparse:
        backup_4x5_sparse(slot_p, weight_p, *args)
    elif kind == 2 and want_policy:
        backup_4x5_policy(dense_p, *args, policy, pol_lo)
    elif kind == 2:
        backup_4x5(dense_p, *args)


@njit(**EXACT_JIT)
def run_direct(
    kind, want_policy, weight_p, cost_t, v_next, neighbours_t, c_lo, width, discount,
    scale, temperature, v_out, out_lo, policy, pol_lo,
):  # fmt: skip
    """The direct fixed kernel of shape ``SHAPES[kind - 1]``, with or without the
    policy: for a run of ``FIXED_SLOTS`` states whose neighbours are runs too (the
    ``m``-th neighbour of state ``c_lo + j`` is ``neighbours_t[m, c_lo] + j``).
    """
    args = (
        weight_p, cost_t, v_next, neighbours_t, c_lo, width, discount, scale,
        temperature, v_out, out_lo,
    )  # fmt: skip
    if kind == 1 and want_policy:
        backup_8x8_sparse_fixed_direct_policy(*args, policy, pol_lo)
    elif kind == 1:
        backup_8x8_sparse_fixed_direct(*args)
    elif kind == 2 and want_policy:
        backup_4x5_sparse_fixed_direct_policy(*args, policy, pol_lo)
    elif kind == 2:
        backup_4x5_sparse_fixed_direct(*args)


@njit(**EXACT_JIT)
def run_forward(
    kind, dense_p, policy, p_lo, mass, total_sa_t, step_weight, s_lo, j_lo, width,
    flow, totals,
):  # fmt: skip
    """The forward kernel of shape ``SHAPES[kind - 1]``."""
    args = (
        dense_p, policy, p_lo, mass, total_sa_t, step_weight, s_lo, j_lo, width, flow,
        totals,
    )  # fmt: skip
    if kind == 1:
        forward_8x8(*args)
    elif kind == 2:
        forward_4x5(*args)
