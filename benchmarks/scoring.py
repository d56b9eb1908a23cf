"""Sampling, anomaly scoring and gradient diagnostics on N x N grids: numpy against numba.

The problem is that of ``benchmarks/dp_scaling.py`` (:func:`dp_scaling.build_problem`): an
8-connected ``make_random_map((N, N), rng=0, slip=0.1)`` whose goal is plain floor, the
terrain state cost, temperature 1, horizon ``2 N``.  For each size and backend, one child
process times

* ``sample_from_cost(mdp, cost, --paths, rng=7, horizon=2N, backend=...)``: a checkpointed
  backward pass and the paths' forward pass (policy rows at the paths' states only, on the
  compiled backend);
* ``anomaly_scores(mdp, cost, paths, horizon=2N, backend=...)`` of those paths: one backward
  pass that keeps the rows of ``Q_t`` and ``pi_t`` the paths read;
* ``gradient_diagnostics(mdp, cost, grid.features, paths, horizon=2N, backend=...)``: the
  exact form, one backward sweep of the policies and of the count moments.

It prints the wall time of each call (the first, which includes loading the kernels from
numba's disk cache), the child's peak RSS (``ru_maxrss`` from ``os.wait4``), whether the two
backends drew the same paths, and the largest relative difference of their scores and of
the diagnostics' standard errors.

```sh
python benchmarks/scoring.py                                  # N = 128, 256, 512
python benchmarks/scoring.py --sizes 1000 --backends numba    # about 75 s
```
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def child(n: int, backend: str, n_paths: int, out: str) -> None:
    """Time one size and backend; the paths and scores go to ``out`` (an ``.npz``)."""
    import numpy as np

    sys.path.insert(0, str(HERE))
    from dp_scaling import build_problem

    import maxent_grid as mg

    grid, cost, _ = build_problem(n)
    horizon = 2 * n
    start = time.perf_counter()
    paths = mg.sample_from_cost(grid.mdp, cost, n_paths, 7, horizon=horizon, backend=backend)
    sampled = time.perf_counter()
    scores = mg.anomaly_scores(grid.mdp, cost, paths, horizon=horizon, backend=backend)
    scored = time.perf_counter()
    diagnostics = mg.gradient_diagnostics(
        grid.mdp, cost, grid.features, paths, horizon=horizon, backend=backend
    )
    diagnosed = time.perf_counter()
    np.savez(
        out,
        states=np.stack([xi.states for xi in paths]),
        scores=scores,
        errors=diagnostics.model_standard_error,
        n_states=grid.n_states,
        times=np.array([sampled - start, scored - sampled, diagnosed - scored]),
    )


def run(n: int, backend: str, n_paths: int, out: Path) -> dict:
    command = [sys.executable, __file__, "--child", str(n), backend, str(n_paths), str(out)]
    proc = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    error = proc.stderr.read().strip().splitlines()
    proc.stderr.close()
    if status != 0:
        return {"error": error[-1] if error else f"exit status {status}"}
    return {"rss_gib": usage.ru_maxrss / 2**20}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="128,256,512", help="comma-separated N")
    parser.add_argument("--backends", default="numpy,numba", help="numpy and/or numba")
    parser.add_argument("--paths", type=int, default=20, help="paths sampled and scored")
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        n, backend, n_paths, out = args.child
        child(int(n), backend, int(n_paths), out)
        return 0
    import tempfile

    import numpy as np

    print(f"# maxent_grid scoring: {os.cpu_count()} cores, python {sys.version.split()[0]}")
    print(f"# {args.paths} paths, 8-connected N x N random map, slip 0.1, horizon 2N")
    header = ("N", "S", "backend", "sample s", "score s", "diagnose s", "RSS GiB")
    print("{:>5} {:>9} {:>8} {:>9} {:>9} {:>10} {:>8}".format(*header))
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(x) for x in args.sizes.split(",")):
            results = {}
            for backend in args.backends.split(","):
                out = Path(tmp) / f"{n}-{backend}.npz"
                info = run(n, backend, args.paths, out)
                if "error" in info:
                    print(f"{n:>5} {'':>9} {backend:>8}  {info['error']}")
                    continue
                data = dict(np.load(out))
                results[backend] = data
                sample_s, score_s, diagnose_s = data["times"]
                size = int(data["n_states"])
                print(
                    f"{n:>5} {size:>9} {backend:>8} {sample_s:>9.2f} {score_s:>9.2f} "
                    f"{diagnose_s:>10.2f} {info['rss_gib']:>8.2f}",
                    flush=True,
                )
            if len(results) == 2:
                a, b = results.values()
                same = a["states"].shape == b["states"].shape and (a["states"] == b["states"]).all()
                diff = np.max(np.abs(a["scores"] - b["scores"]) / np.abs(a["scores"]))
                gap = np.abs(a["errors"] - b["errors"])
                errors = np.max(gap / np.maximum(np.abs(a["errors"]), np.finfo(float).tiny))
                print(
                    f"# N={n}: same paths {bool(same)}, scores agree to {diff:.1e} and the "
                    f"diagnostics' model standard errors to {errors:.1e} (relative)"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
