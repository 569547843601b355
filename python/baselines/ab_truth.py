"""A/B wall time of two builds of the truth profile example, interleaved.

On a loaded machine two criterion runs minutes apart can differ by more than a
change is worth; running the two builds alternately, many times, exposes both to
the same load. Each run is a whole process: start-up, `TruthIntegrator::new` and
the run to the given time (default the paper's 5 s run-up).

    cargo build --release -p rotor-model --example truth_profile   # at commit A, copy the binary
    cargo build --release -p rotor-model --example truth_profile   # at commit B, copy the binary
    python python/baselines/ab_truth.py A/truth_profile B/truth_profile [--runs 25] [--end 5.0]

Prints, per build, the minimum and the median wall time, the ratios, and each
build's state digest line (equal digests: the builds compute the same bits).
"""

import argparse
import statistics
import subprocess
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("binaries", nargs=2, help="two truth_profile executables")
    ap.add_argument("--runs", type=int, default=25, help="runs of each (default 25)")
    ap.add_argument("--end", type=float, default=5.0, help="end time in s (default 5.0)")
    ap.add_argument("--method", default="modal", help="linear method (default modal)")
    a = ap.parse_args()
    if a.runs < 1:
        ap.error(f"--runs must be at least 1, got {a.runs}")
    times = {b: [] for b in a.binaries}
    digest = {}
    for _ in range(a.runs):
        for b in a.binaries:
            t = time.perf_counter()
            out = subprocess.run([b, a.method, str(a.end)], capture_output=True, text=True, check=True)
            times[b].append(time.perf_counter() - t)
            digest[b] = out.stdout.strip().splitlines()[-1]
    stats = {b: (min(v), statistics.median(v)) for b, v in times.items()}
    for b in a.binaries:
        lo, med = stats[b]
        print(f"{b}: min {lo * 1e3:.1f} ms, median {med * 1e3:.1f} ms ({a.runs} runs)")
        print(f"  {digest[b]}")
    (a_lo, a_med), (b_lo, b_med) = stats[a.binaries[0]], stats[a.binaries[1]]
    print(f"first / second: min {a_lo / b_lo:.3f}, median {a_med / b_med:.3f}")


if __name__ == "__main__":
    main()
