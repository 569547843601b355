"""Baseline: one predict + update of the paper's 74-state, 4-measurement EKF
with filterpy 2.0.0's ExtendedKalmanFilter (its documented API).

The matrices come from Rust (`cargo run --release -p ekf --example
export_paper_step`): the estimate x̂, P at sample 700 of the forward-whirl
run (in contact), the Jacobian F of eq. (20), f(x̂) of eq. (17), Q, R, the
selection H (eq. 32) and z. filterpy's predict is x ← F x + B u; the
nonlinear propagation enters as B = f(x̂) − F x̂ with u = 1, so that both
filters take the same step. filterpy's update is the Joseph form (eq. 41),
like ours. The result is compared with ours (dense nalgebra back end).

    python python/baselines/filterpy_step.py out/baselines/paper_step.json [--repeat N] [--json OUT]

BLAS is pinned to one thread (threadpoolctl and the *_NUM_THREADS
variables, set before numpy is imported). The time is the median over
`repeat` calls of predict() + update(); the state is reset before each call,
outside the timed region.
"""

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import filterpy  # noqa: E402
import numpy as np  # noqa: E402
from filterpy.kalman import ExtendedKalmanFilter  # noqa: E402
from threadpoolctl import threadpool_info, threadpool_limits  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("step")
    ap.add_argument("--repeat", type=int, default=2000)
    ap.add_argument("--json", help="write timings and the comparison here")
    args = ap.parse_args()
    with open(args.step) as f:
        d = json.load(f)
    n, m = d["n"], d["m"]
    x0 = np.array(d["x"]).reshape(n, 1)
    p0 = np.array(d["P"])
    F = np.array(d["F"])
    fx = np.array(d["fx"]).reshape(n, 1)
    H = np.zeros((m, n))
    for row, i in enumerate(d["indices"]):
        H[row, i] = 1.0
    z = np.array(d["z"]).reshape(m, 1)

    ekf = ExtendedKalmanFilter(dim_x=n, dim_z=m, dim_u=1)
    ekf.F = F
    ekf.Q = np.array(d["Q"])
    ekf.R = np.array(d["R"])
    ekf.B = fx - F @ x0
    u = np.ones((1, 1))

    def hjac(_x):
        return H

    def hx(x):
        return H @ x

    def step():
        ekf.predict(u)
        ekf.update(z, hjac, hx)

    with threadpool_limits(limits=1):
        times = []
        for _ in range(args.repeat):
            ekf.x = x0.copy()
            ekf.P = p0.copy()
            t0 = time.perf_counter()
            step()
            times.append(time.perf_counter() - t0)
    x_ref = np.array(d["x_after"]).reshape(n, 1)
    p_ref = np.array(d["P_after"])
    result = {
        "median_s": statistics.median(times),
        "repeat": args.repeat,
        "x_rel_diff": float(np.max(np.abs(ekf.x - x_ref)) / np.max(np.abs(x_ref))),
        "P_rel_diff": float(np.max(np.abs(ekf.P - p_ref)) / np.max(np.abs(p_ref))),
        "filterpy_version": filterpy.__version__,
        "numpy_version": np.__version__,
        "blas": [
            {k: i.get(k) for k in ("internal_api", "version", "num_threads")} for i in threadpool_info()
        ],
    }
    print(json.dumps(result, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
