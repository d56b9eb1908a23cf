"""Whether ``backend="auto"`` should take the compiled pass on an MDP (no numba import).

The compiled kernels (:mod:`maxent_grid._kernels`) re-encode an MDP as a few shared
*patterns* (the probabilities of each state's moves, relative to its own neighbours) and pad
every state's neighbour list to the longest one.  On a grid that is compact: an
8-connected 1000 x 1000 map with slip has a few dozen patterns and every state 8 or 9
neighbours.  Two kinds of MDP break it, and the numpy path is then several times faster:

* **irregular dynamics** (random sparse MDPs, estimated physics models): nearly every
  state has a pattern of its own, so the pattern tables are as large as the MDP and no
  longer shared (40,000 states with 1-22 successors per action: 40,001 patterns, 20 s
  against 2.4 s for numpy at horizon 140);
* **one state with many more successors than the rest** (a "hub"): every state is padded
  to its count (a 160 x 160 grid plus one state with 50 successors per action: 399
  neighbours per state, 8.2 s against 0.4 s for numpy).

:func:`compiled_pass_suits` detects both from the MDP's own arrays, without building the
encoding (which takes seconds on exactly these MDPs).
"""

from __future__ import annotations

import numpy as np

from .mdp import TabularMDP

__all__ = ["compiled_pass_suits"]

#: The compiled pass is refused when the live state with the most distinct successors has
#: more than this many times the mean number (the padding multiplies the kernels' work).
MAX_PADDING = 4.0
#: ... or when more than this fraction of a sample of live states have distinct patterns.
MAX_PATTERN_FRACTION = 1.0 / 8.0
#: The sample: this many live states, evenly spaced over the state numbering.
PATTERN_SAMPLE = 4096
#: A few distinct patterns always pass (a small map has many border patterns per state,
#: and tables that small stay in the first-level cache).
FEW_PATTERNS = 64


def compiled_pass_suits(mdp: TabularMDP) -> bool:
    """Whether the compiled pass's encoding of ``mdp`` is compact (cached on ``mdp``).

    Parameters
    ----------
    mdp : TabularMDP

    Returns
    -------
    bool
        False when the live (non-terminal) state with the most distinct successors has
        more than :data:`MAX_PADDING` times the mean number (:func:`successor_counts`:
        the kernels pad every state's neighbour list to the longest), or when more
        than :data:`MAX_PATTERN_FRACTION` of :data:`PATTERN_SAMPLE` evenly spaced live
        states (and more than :data:`FEW_PATTERNS`) have distinct moves.  Two states
        have the same moves when each move goes to the successor of the same rank among
        the state's own successors, with a bit-identical probability.  The kernels'
        patterns are coarser (they also merge a successor that one action lists twice), so
        this counts at least as many distinct patterns among the sampled states as the
        kernels have among them: a compact encoding may be missed, a sample that sprawls is
        never taken for compact.
    """
    cached = mdp.__dict__.get("_compiled_pass_suits")
    if cached is None:
        cached = _suits(mdp)
        mdp.__dict__["_compiled_pass_suits"] = cached
    return cached


def _suits(mdp: TabularMDP) -> bool:
    live = np.flatnonzero(~mdp.terminal)
    if live.size == 0:
        return True
    successors = successor_counts(mdp, live)
    if successors.max() > MAX_PADDING * max(float(successors.mean()), 1.0):
        return False
    if live.size <= PATTERN_SAMPLE:
        sample = live
    else:
        sample = live[np.linspace(0, live.size - 1, PATTERN_SAMPLE).astype(np.int64)]
    distinct = distinct_moves(mdp, sample)
    return distinct <= max(FEW_PATTERNS, MAX_PATTERN_FRACTION * sample.size)


def _first_successors(mdp: TabularMDP, states: np.ndarray) -> tuple[np.ndarray, ...]:
    """For each of ``states``: its move probabilities ``prob`` (flattened over actions and
    slots), their successors sorted (``ordered``, ``n_states`` for the moves of
    probability 0), the sorting ``order``, and ``first``: where each distinct successor
    first appears in ``ordered``."""
    n_actions, n_slots = mdp.successors.shape[1:]
    prob = mdp.probabilities[states].reshape(states.size, n_actions * n_slots)
    flat = np.where(prob > 0, mdp.successors[states].reshape(prob.shape), mdp.n_states)
    order = np.argsort(flat.astype(np.int64), axis=1, kind="stable")
    ordered = np.take_along_axis(flat, order, axis=1)
    first = ordered < mdp.n_states
    first[:, 1:] &= ordered[:, 1:] != ordered[:, :-1]
    return prob, order, first


def successor_counts(mdp: TabularMDP, states: np.ndarray, chunk: int = 1 << 16) -> np.ndarray:
    """The number of distinct successors (of positive probability, over all actions) of
    each of ``states``: the neighbour lists the kernels pad to the longest one.  Computed
    ``chunk`` states at a time, so the transient memory stays small."""
    counts = np.empty(states.size, dtype=np.int64)
    for lo in range(0, states.size, chunk):
        part = states[lo : lo + chunk]
        counts[lo : lo + part.size] = _first_successors(mdp, part)[2].sum(axis=1)
    return counts


def distinct_moves(mdp: TabularMDP, states: np.ndarray) -> int:
    """How many of ``states`` have distinct moves (see :func:`compiled_pass_suits`)."""
    prob, order, first = _first_successors(mdp, states)
    rank = np.empty(prob.shape, dtype=np.int64)
    np.put_along_axis(rank, order, np.cumsum(first, axis=1) - 1, axis=1)
    rank = np.where(prob > 0, rank, -1)  # each move as the rank of its successor: numbering-free
    keys = np.concatenate([rank.view(np.uint64), np.ascontiguousarray(prob).view(np.uint64)], 1)
    return int(np.unique(keys, axis=0).shape[0])
