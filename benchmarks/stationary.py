"""Stationary soft value iteration against soft policy iteration, by discount and map size.

    python benchmarks/stationary.py [--sizes 32,64,128] [--discounts 0.9,0.99,0.999,0.9999]

For each random N x N map (8-connected, slip 0.1, the benchmark map of ``dp_scaling``) and
discount, it solves ``soft_value_iteration(horizon=None)`` both ways at the default ``tol``
and prints the wall time, the number of iterations (backups), whether it converged, and the
largest relative gap between the two value vectors.  Value iteration is capped at
``--max-sweeps`` backups (it needs about ``log(tol) / log(discount)`` of them); a capped
run is marked and its gap is its error.  Nothing here is asserted: the figures are printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

import numpy as np

import maxent_grid as mg


def benchmark_map(n: int) -> mg.GridWorld:
    return mg.make_random_map((n, n), rng=n, connectivity=8, slip=0.1)


def timed_solve(grid: mg.GridWorld, discount: float, method: str, max_iter: int):
    cost = grid.cost({name: 1.0 for name in grid.feature_names})
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        sol = mg.soft_value_iteration(
            grid.mdp, cost, horizon=None, discount=discount, method=method, max_iter=max_iter
        )
    return time.perf_counter() - start, sol


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="32,64,128")
    parser.add_argument("--discounts", default="0.9,0.99,0.999,0.9999")
    parser.add_argument("--max-sweeps", type=int, default=30_000)
    args = parser.parse_args(argv)
    sizes = [int(x) for x in args.sizes.split(",")]
    discounts = [float(x) for x in args.discounts.split(",")]
    print(f"# maxent_grid stationary solvers: {os.cpu_count()} cores, python "
          f"{platform.python_version()}, tol {mg.dp.DEFAULT_TOL:g}, temperature 1")  # fmt: skip
    print(f"{'N':>5} {'S':>7} {'discount':>9} {'VI s':>8} {'VI iters':>9} {'PI s':>8} "
          f"{'PI iters':>9} {'speed-up':>9} {'rel gap':>9}")  # fmt: skip
    for n in sizes:
        grid = benchmark_map(n)
        for discount in discounts:
            vi_time, vi = timed_solve(grid, discount, "value_iteration", args.max_sweeps)
            pi_time, pi = timed_solve(grid, discount, "policy_iteration", args.max_sweeps)
            finite = np.isfinite(pi.values)
            gap = np.abs(vi.values[finite] - pi.values[finite]).max() / max(
                1.0, np.abs(pi.values[finite]).max()
            )
            vi_iters = f"{vi.n_iterations}{'' if vi.converged else '*'}"
            pi_iters = f"{pi.n_iterations}{'' if pi.converged else '*'}"
            print(f"{n:>5} {grid.mdp.n_states:>7} {discount:>9g} {vi_time:>8.3f} {vi_iters:>9} "
                  f"{pi_time:>8.3f} {pi_iters:>9} {vi_time / pi_time:>8.1f}x {gap:>9.2g}",
                  flush=True)  # fmt: skip
    print("# * = stopped at the cap without converging (value iteration: --max-sweeps)")


if __name__ == "__main__":
    main()
