"""Baseline: the paper's 5 s run-up at a 10 µs step in plain numpy/scipy.

What an engineer would write for the truth model of issue 8: the matrices A
and B of eq. (13) exported from Rust (`cargo run --release -p rotor-model
--example export_truth_model`), an exact discretisation with scipy's expm,
and a Python loop over 500,000 sub-steps with the contact force (eq. 7)
evaluated at the start of each sub-step and held over it (ZOH). The
unbalance uses the same cubic Hermite interpolation as our integrator
(Γ₁..Γ₃ from the chained block exponential), so the pre-contact states
must agree to rounding; in contact the rub amplifies rounding, so the
whirl statistics of the last second are compared (docs/truth-step.md).

    python python/baselines/numpy_truth.py out/baselines/truth_model.json [--repeat N] [--json OUT]

BLAS is pinned to one thread (threadpoolctl and the *_NUM_THREADS
variables, set before numpy is imported).
"""

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402


def discretize(a, b, h, degree):
    """Φ and Γ_0..Γ_degree of expm of the chain [[A h, B h, 0..], [0, 0, I..], ..]."""
    n, m = b.shape
    size = n + (degree + 1) * m
    big = np.zeros((size, size))
    big[:n, :n] = a * h
    big[:n, n:n + m] = b * h
    for j in range(degree):
        r = n + j * m
        big[r:r + m, r + m:r + 2 * m] = np.eye(m)
    e = scipy.linalg.expm(big)
    phi = e[:n, :n]
    gammas = [e[:n, n + j * m:n + (j + 1) * m] * h**j for j in range(degree + 1)]
    return phi, gammas


def run(model):
    n_dof = model["n_dof"]
    a = np.array(model["A"])
    b = np.array(model["B"])
    h = model["h"]
    steps = int(round(model["duration"] / h))
    uc = model["unbalance_cols"]
    cc = model["contact_cols"]
    gcol = model["gravity_col"]
    iy, ix, ivy, ivx = model["contact_dofs"]
    r0, rr = model["clearance"], model["rotor_radius"]
    kbar, mu = model["k_s"] * 1e9, model["mu"]
    me, phase = model["unbalance_me"], model["unbalance_phase"]
    wf, tau = model["omega_final"], model["tau"]

    phi, g = discretize(a, b, h, 3)
    g0 = g[0]
    # higher Taylor terms of the unbalance only: [Γ1 Γ2 Γ3] on its columns
    ghi = np.hstack([gj[:, uc] for gj in g[1:]])
    q = np.zeros(2 * n_dof)
    u0 = np.zeros(b.shape[1])
    u0[gcol] = 1.0
    chi = np.zeros(6)

    def speed(t):
        e = math.exp(-t / tau)
        return wf * (1.0 - e), wf / tau * e, wf * (t + tau * math.expm1(-t / tau))

    def unb(w, dw, p):
        amp = me * w * w
        damp = 2.0 * me * w * dw
        s, c = math.sin(p + phase), math.cos(p + phase)
        return amp * s, amp * c, damp * s + amp * w * c, damp * c - amp * w * s

    out = {}
    first_contact = None
    contact_steps_45 = 0
    force_sum, force_n = 0.0, 0
    whirl_raw = math.atan2(q[iy], q[ix])
    whirl = whirl_raw
    whirl_4 = None
    k4 = int(round(4.0 / h))
    k05 = int(round(0.5 / h))
    w1, dw1, p1 = speed(0.0)
    f1 = unb(w1, dw1, p1)
    t0 = time.perf_counter()
    for k in range(steps):
        if k == k05:
            out["eta_0_5"] = q.copy()
        if k == k4:
            whirl_4 = whirl
        w0, dw0, p0 = w1, dw1, p1
        f0 = f1
        w1, dw1, p1 = speed((k + 1) * h)
        f1 = unb(w1, dw1, p1)
        # cubic Hermite of each unbalance component → Taylor coefficients
        for comp in range(2):
            a0, b0, a1, b1 = f0[comp], f0[comp + 2], f1[comp], f1[comp + 2]
            c2 = (3.0 * (a1 - a0) / h - 2.0 * b0 - b1) / h
            c3 = (2.0 * (a0 - a1) / h + b0 + b1) / (h * h)
            u0[uc[comp]] = a0
            chi[comp] = b0
            chi[2 + comp] = 2.0 * c2
            chi[4 + comp] = 6.0 * c3
        # contact force of eq. (7), geometric slip velocity, held over the step
        y, x, vy, vx = q[iy], q[ix], q[ivy], q[ivx]
        d = math.hypot(y, x)
        fy = fx = 0.0
        if d > 0.0 and d >= r0:
            v = (x * vy - y * vx) / d + w0 * rr
            gam = 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)
            s = kbar * (d - r0) / d
            fy = s * (-y - gam * mu * x)
            fx = s * (-x + gam * mu * y)
            if first_contact is None:
                first_contact = k * h
            if k >= k4:
                contact_steps_45 += 1
        u0[cc[0]] = fy
        u0[cc[1]] = fx
        q = phi @ q + g0 @ u0 + ghi @ chi
        raw = math.atan2(q[iy], q[ix])
        dd = raw - whirl_raw
        if dd > math.pi:
            dd -= 2 * math.pi
        elif dd < -math.pi:
            dd += 2 * math.pi
        whirl += dd
        whirl_raw = raw
        if k + 1 > k4 and (k + 1 - k4) % 10 == 0:
            # |F_c| at the new grid point, as our integrator's contact_forces()
            y, x, vy, vx = q[iy], q[ix], q[ivy], q[ivx]
            d = math.hypot(y, x)
            if d > 0.0 and d >= r0:
                force_sum += kbar * (d - r0) * math.sqrt(1.0 + mu * mu) if mu else kbar * (d - r0)
            force_n += 1
    wall = time.perf_counter() - t0
    out.update(
        first_contact=first_contact,
        whirl_rate_4_5=whirl - whirl_4,
        contact_fraction_4_5=contact_steps_45 / (steps - k4),
        mean_force_4_5=force_sum / force_n,
    )
    return wall, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", help="write timings and the comparison here")
    args = ap.parse_args()
    with open(args.model) as f:
        model = json.load(f)
    with threadpool_limits(limits=1):
        walls = []
        for _ in range(args.repeat):
            wall, out = run(model)
            walls.append(wall)
    ours = model["ours"]
    eta_ref = np.array(ours["eta_0_5"])
    rel = float(np.max(np.abs(out["eta_0_5"] - eta_ref)) / np.max(np.abs(eta_ref)))
    result = {
        "median_s": statistics.median(walls),
        "walls_s": walls,
        "eta_0_5_rel_diff": rel,
        "numpy": {k: out[k] for k in ("first_contact", "whirl_rate_4_5", "contact_fraction_4_5", "mean_force_4_5")},
        "ours": {k: ours[k] for k in ("first_contact", "whirl_rate_4_5", "contact_fraction_4_5", "mean_force_4_5")},
        "numpy_version": np.__version__,
        "scipy_version": scipy.__version__,
    }
    print(json.dumps(result, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
