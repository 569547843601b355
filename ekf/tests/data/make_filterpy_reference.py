#!/usr/bin/env python3
"""Reference data for ekf/tests/filterpy_crosscheck.rs.

One predict + update of filterpy 2.0.0's ExtendedKalmanFilter, through its
documented API, on a fixed 74-state, 4-measurement problem built from SEED.

Run from the workspace root, in the pinned venv (python/requirements.txt:
filterpy==2.0.0, numpy==2.2.6, scipy==1.15.3):

    .venv/bin/python ekf/tests/data/make_filterpy_reference.py

It writes ekf/tests/data/filterpy_ekf_74.txt (every float as Python's repr,
which round-trips exactly). The Rust test only reads that file; it never runs
Python.

The problem mirrors the paper's estimator (Spiller & Söffker 2021, Section 3)
in shape, with random numbers:

  f(x) = F0 x + g1 * (a * x[16] * x[72]) + g2 * (a * x[17] * x[73])

(zero-based indices: x[16], x[17] play y5, x5; x[72], x[73] play k_s, mu),
so the Jacobian is F0 plus a rank-2 correction in the four columns
16, 17, 72, 73, like eq. (20). H selects the entries 4, 5, 28, 29
(y2, x2, y8, x8; eq. 32). F0 = 0.9 G / sqrt(74) with G standard normal;
P0, Q, R are dense SPD.

filterpy's EKF (filterpy/kalman/EKF.py) was read in the venv:
  predict(): x = predict_x(u) (default F x + B u; the documented way to use
             a nonlinear f is to override predict_x, done below), then
             P = F P F^T + Q with the Jacobian the user stored in self.F.
  update():  S = H P H^T + R, SI = scipy.linalg.inv(S), K = P H^T SI,
             y = z - Hx(x), x = x + K y,
             P = (I - K H) P (I - K H)^T + K R K^T   (Joseph form, eq. 41).
The script asserts that the installed update() still contains that Joseph
line, so a different filterpy cannot silently produce other data.
"""

import inspect
import math
import pathlib

import numpy as np
import scipy
import filterpy
from filterpy.kalman import ExtendedKalmanFilter

SEED = 20210503
N = 74
M = 4
MEASURED = [4, 5, 28, 29]
COUPLINGS = [(16, 72), (17, 73)]
GAIN = 0.3

OUT = pathlib.Path(__file__).with_name("filterpy_ekf_74.txt")


def spd(rng, n, scale, floor):
    a = rng.standard_normal((n, n))
    s = a @ a.T * (scale / n) + floor * np.eye(n)
    return 0.5 * (s + s.T)


def main():
    assert filterpy.__version__ == "2.0.0", filterpy.__version__
    src = inspect.getsource(ExtendedKalmanFilter.update)
    joseph = "self.P = dot(I_KH, self.P).dot(I_KH.T) + dot(self.K, R).dot(self.K.T)"
    assert joseph in src, "filterpy's EKF update is not the Joseph form"
    assert "self.P = dot(self.F, self.P).dot(self.F.T) + self.Q" in inspect.getsource(
        ExtendedKalmanFilter.predict
    )

    rng = np.random.default_rng(SEED)
    f0 = 0.9 * rng.standard_normal((N, N)) / math.sqrt(N)
    g = rng.standard_normal((N, len(COUPLINGS))) / math.sqrt(N)
    p0 = spd(rng, N, 1.0, 0.5)
    q = spd(rng, N, 0.01, 0.01)
    r = spd(rng, M, 0.1, 0.1)
    x0 = rng.standard_normal(N)
    h = np.zeros((M, N))
    for row, i in enumerate(MEASURED):
        h[row, i] = 1.0

    def f(x):
        out = f0 @ x
        for c, (i, j) in enumerate(COUPLINGS):
            out = out + g[:, c] * (GAIN * x[i] * x[j])
        return out

    def jacobian(x):
        jac = f0.copy()
        for c, (i, j) in enumerate(COUPLINGS):
            jac[:, i] += g[:, c] * (GAIN * x[j])
            jac[:, j] += g[:, c] * (GAIN * x[i])
        return jac

    # A measurement near the prediction, as in a working filter.
    z = h @ f(x0) + rng.standard_normal(M)

    class BilinearEkf(ExtendedKalmanFilter):
        def predict_x(self, u=0):
            self.x = f(self.x.ravel()).reshape(N, 1)

    ekf = BilinearEkf(dim_x=N, dim_z=M)
    ekf.x = x0.reshape(N, 1).copy()
    ekf.P = p0.copy()
    ekf.Q = q.copy()
    ekf.R = r.copy()
    ekf.F = jacobian(x0)  # Jacobian at the old estimate (eq. 38)
    ekf.predict()
    x_prior = ekf.x.ravel().copy()
    p_prior = ekf.P.copy()
    ekf.update(z.reshape(M, 1), HJacobian=lambda x: h, Hx=lambda x: h @ x)
    assert ekf.y.shape == (M, 1), ekf.y.shape
    x_post = ekf.x.ravel().copy()
    p_post = ekf.P.copy()
    innovation = ekf.y.ravel().copy()
    s = ekf.S.copy()
    nis = ekf.mahalanobis ** 2

    # Sanity: the same step written out with numpy (not part of the data).
    pp = jacobian(x0) @ p0 @ jacobian(x0).T + q
    k = pp @ h.T @ np.linalg.inv(h @ pp @ h.T + r)
    ikh = np.eye(N) - k @ h
    assert np.allclose(p_prior, pp, rtol=0, atol=1e-13)
    assert np.allclose(p_post, ikh @ pp @ ikh.T + k @ r @ k.T, rtol=0, atol=1e-13)

    lines = [
        "# filterpy 2.0.0 ExtendedKalmanFilter, one predict + update.",
        "# Made by make_filterpy_reference.py (see README.md in this folder).",
        f"# numpy {np.__version__}, scipy {scipy.__version__}, filterpy {filterpy.__version__}, seed {SEED}.",
        "# Records: 'scalar NAME v', 'indices NAME k i...', 'vector NAME n' + n values,",
        "# 'matrix NAME r c' + r*c values (row-major, one row per line). Floats are repr().",
    ]

    def scalar(name, v):
        lines.append(f"scalar {name} {float(v)!r}")

    def indices(name, idx):
        lines.append(f"indices {name} {len(idx)} " + " ".join(str(int(i)) for i in idx))

    def vector(name, v):
        lines.append(f"vector {name} {len(v)}")
        lines.append(" ".join(repr(float(e)) for e in v))

    def matrix(name, a):
        lines.append(f"matrix {name} {a.shape[0]} {a.shape[1]}")
        for row in a:
            lines.append(" ".join(repr(float(e)) for e in row))

    scalar("gain", GAIN)
    indices("measured", MEASURED)
    indices("coupling_i", [i for i, _ in COUPLINGS])
    indices("coupling_j", [j for _, j in COUPLINGS])
    matrix("F0", f0)
    matrix("coupling_directions", g)
    matrix("P0", p0)
    matrix("Q", q)
    matrix("R", r)
    vector("x0", x0)
    vector("z", z)
    vector("x_prior", x_prior)
    matrix("P_prior", p_prior)
    vector("innovation", innovation)
    matrix("S", s)
    scalar("nis", nis)
    vector("x_post", x_post)
    matrix("P_post", p_post)
    OUT.write_text("\n".join(lines) + "\n")
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes); nis = {nis!r}")


if __name__ == "__main__":
    main()
