"""Scaling of one MaxEnt gradient evaluation on N x N grids: maxent_grid and its peers.

One gradient evaluation is ``expected_visitation`` (the fused backward + forward pass) plus
the expected feature counts ``np.tensordot(state_actions, grid.features, 2)``, at horizon
``2 N``, temperature 1, on an 8-connected random map with slip 0.1 (see
:func:`build_problem`).  Every measurement runs in its own child process, whose peak
resident memory (``ru_maxrss`` from ``os.wait4``) is reported, so sizes do not contaminate
each other.  An evaluation shorter than ``REPEAT_BUDGET`` is repeated (at most
``MAX_REPEATS`` calls within that budget, for every runner alike) and the best time is
reported next to the first.  The script also measures the machine's copy bandwidth and,
for the compiled backend, the bytes its kernels stream per time step
(``maxent_grid._kernels.LAST_RUN``), and prints the resulting bandwidth bound next to the
measured time per step.

Peers (run with ``--peer-python``, an interpreter of the environment made as in
``benchmarks/README.md``; skipped with a printed reason when unavailable):

* ``imitation``: ``mce_partition_fh`` + ``mce_occupancy_measures`` on a
  ``seals.base_envs.TabularModelMDP`` with the dense ``(S, A, S)`` transition tensor.
  Conversion: ``reward = -cost`` (a state reward: the benchmark cost is a state cost, the
  only kind ``mce_partition_fh`` takes), the same horizon (``Q[H-1] = reward``: our
  terminal cost 0), temperature 1 (imitation has none), and no terminal states (imitation
  has none; the benchmark map's goal is plain floor).  Then ``V_imitation[0] = -V_0`` and
  ``sum_t D[t, :, None] * pi[t] = state_actions``; the script checks both against
  maxent_grid's numpy backend (outside the timing) and prints the largest relative gap.
* ``irl-maxent``: ``maxent.compute_expected_svf`` with ``p_transition[s, s', a]`` (the
  dense tensor transposed), ``reward = -cost``.  It implements Ziebart et al. (2008): a
  fixed ``2 S`` backward sweeps in linear space (``exp(reward)``) from ``Z = 1`` at
  terminal states, which it needs, so it gets the map's goal cell as terminal, and a
  first-exit forward pass iterated to a change below ``1e-5``.  That is a different
  model from the finite-horizon one, so only its cost is compared (and whether its
  result is finite: ``exp`` of long paths' rewards underflows).

Usage::

    python benchmarks/dp_scaling.py                      # default sizes and caps
    python benchmarks/dp_scaling.py --sizes 10,20,40 --backends numba
    python benchmarks/dp_scaling.py --peer-python /tmp/peers/bin/python --numpy-max 1000
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

SIZES = (10, 20, 40, 80, 160, 320, 640, 1000)
SLIP = 0.1
SEED = 0
#: State cost of the benchmark map by terrain (step length gets weight 0: a state cost).
TERRAIN_COST = {"free": 1.0, "grass": 2.0, "water": 5.0}
DEFAULT_PEER_PYTHON = "/tmp/peers/bin/python"
HERE = Path(__file__).resolve()


# --------------------------------------------------------------------- the problem
def build_problem(n: int, seed: int = SEED, slip: float = SLIP):
    """``(grid, cost, goal_states)``: an ``n x n`` 8-connected random map with slip.

    The map's goal is turned into plain floor, so the MDP has no terminal states (the
    form every peer can represent); ``goal_states`` names it for irl-maxent, which needs
    one.  ``cost`` is the state cost ``TERRAIN_COST`` of each state's terrain.
    """
    import numpy as np

    import maxent_grid as mg

    original = mg.make_random_map((n, n), rng=seed, connectivity=8, slip=slip)
    goals = original.goal_states
    cells = np.where(original.cells == "G", ".", original.cells)
    grid = mg.GridWorld.from_cells(cells, connectivity=8, slip=slip)
    weights = {k: v for k, v in TERRAIN_COST.items() if f"terrain:{k}" in grid.feature_names}
    cost = grid.cost(weights)[:, 0]
    return grid, cost, goals


def dense_transitions(mdp):
    """The ``(S, A, S)`` transition tensor (peers only; it caps them near 80 x 80)."""
    import numpy as np

    n_states, n_actions, _ = mdp.successors.shape
    dense = np.zeros((n_states, n_actions, n_states))
    s_idx, a_idx, _ = np.indices(mdp.successors.shape)
    np.add.at(dense, (s_idx, a_idx, mdp.successors), mdp.probabilities)
    return dense


# ------------------------------------------------------------------------ children
def child_maxent_grid(n: int, backend: str) -> dict:
    import numpy as np

    import maxent_grid as mg

    if backend == "numba":  # load (or compile) every kernel outside the timing
        tiny = mg.GridWorld.from_text("S..\n...", connectivity=8, slip=SLIP)
        for spacing in (2, None):  # the blocked pass, then the single call
            mg.expected_visitation(
                tiny.mdp, np.ones(tiny.n_states), horizon=8, checkpoint_every=spacing,
                backend="numba",
            )  # fmt: skip
    t0 = time.perf_counter()
    grid, cost, _ = build_problem(n)
    build = time.perf_counter() - t0
    rss_build = _maxrss_self()
    horizon = 2 * n

    def gradient():
        ev = mg.expected_visitation(grid.mdp, cost, horizon=horizon, backend=backend)
        return np.tensordot(ev.state_actions, grid.features, 2)

    counts, first, best, repeats = _best_time(gradient)
    out = dict(
        n_states=grid.n_states,
        horizon=horizon,
        build=build,
        first=first,
        gradient=best,
        repeats=repeats,
        rss_build=rss_build,
        checksum=float(counts.sum()),
    )
    if backend == "numba":
        from maxent_grid import _kernels

        out["bytes"] = _kernels.LAST_RUN["bytes"]
        out["segment"] = _kernels.LAST_RUN["segment"]
    return out


def child_imitation(n: int) -> dict:
    import numpy as np
    from imitation.algorithms.mce_irl import mce_occupancy_measures, mce_partition_fh
    from seals.base_envs import TabularModelMDP

    import maxent_grid as mg

    grid, cost, _ = build_problem(n)
    horizon = 2 * n
    t0 = time.perf_counter()
    env = TabularModelMDP(
        transition_matrix=dense_transitions(grid.mdp),
        reward_matrix=-cost,
        horizon=horizon,
        initial_state_dist=np.array(grid.mdp.initial),
    )
    build = time.perf_counter() - t0
    rss_build = _maxrss_self()

    def gradient():
        values, _, policy = mce_partition_fh(env)
        visits, _ = mce_occupancy_measures(env, pi=policy)
        state_actions = np.einsum("ts,tsa->sa", visits[:-1], policy)
        return values, state_actions, np.tensordot(state_actions, grid.features, 2)

    (values, state_actions, counts), first, best, repeats = _best_time(gradient)
    ref = mg.expected_visitation(grid.mdp, cost, horizon=horizon, backend="numpy")
    gap_sa = _rel_gap(state_actions, ref.state_actions)
    gap_v = _rel_gap(-values[0], ref.values)
    return dict(
        n_states=grid.n_states,
        horizon=horizon,
        build=build,
        first=first,
        gradient=best,
        repeats=repeats,
        rss_build=rss_build,
        checksum=float(counts.sum()),
        note=f"vs maxent_grid: rho {gap_sa:.1e}, V_0 {gap_v:.1e}",
    )


def child_irl_maxent(n: int) -> dict:
    import numpy as np
    from irl_maxent import maxent

    grid, cost, goals = build_problem(n)
    t0 = time.perf_counter()
    p_transition = dense_transitions(grid.mdp).transpose(0, 2, 1)  # [from, to, action]
    build = time.perf_counter() - t0
    rss_build = _maxrss_self()

    def gradient():
        with np.errstate(all="ignore"):
            svf = maxent.compute_expected_svf(
                p_transition, np.array(grid.mdp.initial), list(goals), -cost, eps=1e-5
            )
            return svf, grid.features[:, 0, :].T @ svf  # state features

    (svf, counts), first, best, repeats = _best_time(gradient)
    finite = bool(np.isfinite(svf).all())
    return dict(
        n_states=grid.n_states,
        horizon=None,  # 2 S fixed backward sweeps, then a forward pass to convergence
        build=build,
        first=first,
        gradient=best,
        repeats=repeats,
        rss_build=rss_build,
        checksum=float(np.nan_to_num(counts).sum()),
        note="result finite" if finite else "result NaN (exp(reward) underflow)",
    )


def child_bandwidth() -> dict:
    """Copy bandwidth (bytes read + written per second) of numpy and of 2 numba threads."""
    import numpy as np

    src = np.ones(2**27)  # 1 GiB
    dst = np.empty_like(src)
    np.copyto(dst, src)
    best = {}
    t = min(_timed(lambda: np.copyto(dst, src)) for _ in range(10))
    best["numpy"] = 2 * src.nbytes / t
    try:
        import numba
    except ImportError:
        return best

    @numba.njit(parallel=True)
    def copy(out, inp):
        for i in numba.prange(inp.size):
            out[i] = inp[i]

    copy(dst, src)
    t = min(_timed(lambda: copy(dst, src)) for _ in range(10))
    best[f"numba ({numba.get_num_threads()} threads)"] = 2 * src.nbytes / t
    return best


#: Short evaluations are repeated (as ``timeit`` does) until this many seconds have been
#: spent or ``MAX_REPEATS`` calls made, and the best call is reported, for every runner
#: alike; an evaluation that takes longer runs once.
REPEAT_BUDGET = 1.0
MAX_REPEATS = 20


def _best_time(fn):
    """``(result, first, best, repeats)``: the first call's time (it builds the caches
    a first evaluation builds: operators, layouts) and the best of the repeated calls."""
    t0 = time.perf_counter()
    result = fn()
    first = best = spent = time.perf_counter() - t0
    repeats = 1
    while spent + best < REPEAT_BUDGET and repeats < MAX_REPEATS:
        t0 = time.perf_counter()
        fn()
        took = time.perf_counter() - t0
        best, spent, repeats = min(best, took), spent + took, repeats + 1
    return result, first, best, repeats


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _rel_gap(actual, desired) -> float:
    import numpy as np

    actual, desired = np.asarray(actual), np.asarray(desired)
    scale = np.abs(desired).max(initial=1e-300)
    return float(np.max(np.abs(actual - desired)) / scale)


def _maxrss_self() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB -> GiB


# -------------------------------------------------------------------------- parent
def run_child(python: str, args: list[str], timeout: float) -> dict:
    """Run this script as a child; its JSON result plus its own peak RSS and CPU time."""
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    proc = subprocess.Popen(
        [python, str(HERE), "--child", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    deadline = time.monotonic() + timeout
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if time.monotonic() > deadline:
            proc.kill()
            os.wait4(proc.pid, 0)
            return {"error": f"stopped after the {timeout:.0f} s cap"}
        time.sleep(0.05)
    out, err = proc.stdout.read(), proc.stderr.read()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        lines = [line for line in err.strip().splitlines() if line.strip()]
        return {"error": (lines[-1] if lines else f"exit code {proc.returncode}")[:120]}
    result = json.loads(out.strip().splitlines()[-1])
    result["rss_peak"] = usage.ru_maxrss / 2**20  # KiB -> GiB
    result["cpu"] = usage.ru_utime + usage.ru_stime
    return result


def peer_available(python: str | None, module: str) -> str | None:
    """None if ``python`` can import ``module``, else the reason it cannot."""
    if python is None:
        return "no --peer-python given and no default peer environment found"
    if not Path(python).exists():
        return f"{python} does not exist (make the peer environment: benchmarks/README.md)"
    probe = subprocess.run(
        [python, "-c", f"import {module}"], capture_output=True, text=True, timeout=300
    )
    if probe.returncode != 0:
        lines = probe.stderr.strip().splitlines()
        return f"cannot import {module} in {python}: {lines[-1] if lines else '?'}"
    return None


COLUMNS = (
    ("N", 5),
    ("S", 8),
    ("runner", 18),
    ("build s", 8),
    ("first s", 8),
    ("grad s", 9),
    ("ms/step", 9),
    ("RSS GiB", 8),
    ("MB/step", 8),
    ("GB/s", 5),
    ("bound ms", 9),
    ("ratio", 6),
    ("load", 5),
    ("note", 0),
)


def print_row(values: list[str]) -> None:
    cells = [str(v).rjust(w) if w else str(v) for v, (_, w) in zip(values, COLUMNS, strict=True)]
    print("  ".join(cells), flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default=",".join(map(str, SIZES)), help="comma-separated N")
    parser.add_argument("--backends", default="numpy,numba", help="maxent_grid backends")
    parser.add_argument("--numpy-max", type=int, default=640, help="largest N for numpy")
    parser.add_argument("--peers", default="imitation,irl-maxent", help="peers to run ('' none)")
    parser.add_argument("--peer-python", default=None, help="interpreter of the peer env")
    parser.add_argument("--peer-max", type=int, default=80, help="largest N for the peers")
    parser.add_argument("--peer-timeout", type=float, default=60.0, help="seconds per peer run")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds per own run")
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.child:
        kind, rest = args.child[0], args.child[1:]
        if kind == "bandwidth":
            result = child_bandwidth()
        elif kind == "maxent_grid":
            result = child_maxent_grid(int(rest[0]), rest[1])
        elif kind == "imitation":
            result = child_imitation(int(rest[0]))
        elif kind == "irl-maxent":
            result = child_irl_maxent(int(rest[0]))
        else:
            raise SystemExit(f"unknown child {kind!r}")
        print(json.dumps(result))
        return 0

    sizes = [int(s) for s in args.sizes.split(",") if s]
    backends = [b for b in args.backends.split(",") if b]
    peers = [p for p in args.peers.split(",") if p]
    peer_python = args.peer_python
    if peer_python is None and Path(DEFAULT_PEER_PYTHON).exists():
        peer_python = DEFAULT_PEER_PYTHON

    print(f"# maxent_grid dp_scaling: {os.cpu_count()} cores, python {sys.version.split()[0]}")
    print(f"# one gradient evaluation, 8-connected N x N random map, slip {SLIP}, horizon 2N")
    best_seen = 0.0  # the best copy bandwidth measured so far in this run

    def measure_bandwidth(label: str) -> float | None:
        """Copy bandwidth now (best of numpy and numba), printed; ``None`` if unmeasured."""
        nonlocal best_seen
        bandwidth = run_child(sys.executable, ["bandwidth"], 300)
        if "error" in bandwidth:
            print(f"# copy bandwidth {label}: not measured ({bandwidth['error']})")
            return None
        values = {k: v for k, v in bandwidth.items() if k not in ("rss_peak", "cpu")}
        text = ", ".join(f"{name} {value / 1e9:.1f}" for name, value in values.items())
        print(f"# copy bandwidth (read + write) {label}: {text} GB/s")
        best_seen = max(best_seen, *values.values())
        return max(values.values())

    measure_bandwidth("at the start")
    print("# before each compiled run the copy bandwidth is measured again (GB/s column);")
    print("# bound = bytes the compiled kernels stream per step / the best bandwidth so far")
    print("# ratio = measured ms/step / bound; load = 1-minute load average before the run")
    print("# (the last line repeats the ratios against the best bandwidth of the whole run)")
    print(
        f"# first s = the first evaluation; grad s = the best of repeated ones (* : repeated "
        f"within {REPEAT_BUDGET:g} s, at most {MAX_REPEATS} calls), also for the peers"
    )
    print_row([name for name, _ in COLUMNS])

    runners = [(f"maxent_grid/{b}", sys.executable, ["maxent_grid", b]) for b in backends]
    peer_modules = {"imitation": "imitation.algorithms.mce_irl", "irl-maxent": "irl_maxent"}
    stopped: dict[str, str] = {}
    compiled: list[tuple[int, float, float]] = []  # (N, s per step, bytes per step)
    best_times: dict[int, dict[str, float]] = {}  # N -> runner -> best gradient time
    for peer in peers:
        if peer not in peer_modules:
            print(f"# {peer}: unknown peer, skipped")
            continue
        reason = peer_available(peer_python, peer_modules[peer])
        if reason:
            print(f"# {peer}: skipped: {reason}")
            continue
        runners.append((peer, peer_python, [peer]))

    for n in sizes:
        for name, python, child in runners:
            if name in stopped:
                continue
            is_peer = not name.startswith("maxent_grid")
            if is_peer and n > args.peer_max:
                stopped[name] = f"not run beyond N={args.peer_max} (--peer-max)"
                continue
            if name == "maxent_grid/numpy" and n > args.numpy_max:
                continue
            now = None
            if name == "maxent_grid/numba":
                now = measure_bandwidth(f"before N={n}")
            load = os.getloadavg()[0]
            timeout = args.peer_timeout if is_peer else args.timeout
            res = run_child(python, [child[0], str(n), *child[1:]], timeout)
            if "error" in res:
                blank = [""] * (len(COLUMNS) - 5)
                print_row([n, "", name, *blank, f"{load:.1f}", res["error"]])
                if is_peer:
                    stopped[name] = f"stopped at N={n}: {res['error']}"
                continue
            per_step = res["gradient"] / res["horizon"] if res["horizon"] else None
            mb = bound = ratio = ""
            if "bytes" in res and best_seen:
                stream = res["bytes"] / res["horizon"]
                mb = f"{stream / 1e6:.1f}"
                bound_s = stream / best_seen
                bound = f"{bound_s * 1e3:.3f}"
                ratio = f"{per_step / bound_s:.2f}"
                compiled.append((n, per_step, stream))
            best_times.setdefault(n, {})[name] = res["gradient"]
            note = res.get("note", "")
            if "segment" in res:
                note = f"segment {res['segment']}; cpu {res['cpu']:.0f} s"
            print_row(
                [
                    n,
                    res["n_states"],
                    name,
                    f"{res['build']:.2f}",
                    f"{res['first']:.3g}",
                    f"{res['gradient']:.3g}" + ("" if res["repeats"] == 1 else "*"),
                    "" if per_step is None else f"{per_step * 1e3:.3g}",
                    f"{res['rss_peak']:.2f}",
                    mb,
                    "" if now is None else f"{now / 1e9:.0f}",
                    bound,
                    ratio,
                    f"{load:.1f}",
                    note,
                ]
            )
    for name, why in stopped.items():
        print(f"# {name}: {why}")
    for n, times in best_times.items():
        ours = {k: v for k, v in times.items() if k.startswith("maxent_grid")}
        theirs = {k: v for k, v in times.items() if k not in ours}
        if ours and theirs:
            text = ", ".join(
                f"{name.split('/')[1]} {theirs[peer] / ours[name]:.1f}x faster than {peer}"
                for peer in theirs
                for name in ours
            )
            print(f"# N={n} (best times): {text}")
    if compiled:
        text = ", ".join(f"N={n} {t / (b / best_seen):.2f}" for n, t, b in compiled)
        print(
            f"# ratios against the best copy bandwidth of the run ({best_seen / 1e9:.1f} GB/s): "
            f"{text}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
