"""Binding overhead of `fastslow.distances`: the Python call against the CLI
(`fastslow vpr distances`, .npy in and out) and SciPy's `cdist(metric="cityblock")` on the same
arrays in one run, plus the fixed cost of one call on a 1 × 1 problem.

    python python/bench/distances_overhead.py [--refs 1000] [--queries 200] [--repeat 5]
                                              [--cli target/release/fastslow]

Prints a Markdown table: best wall time of `--repeat` runs for each, the rate in descriptor
comparisons per second, and the largest difference from `fastslow.distances`.
"""

import argparse
import os
import pathlib
import platform
import subprocess
import tempfile
import time

import numpy as np

import fastslow


def best_of(repeat, f):
    """Smallest wall time of `repeat` calls of f, seconds, and f's last result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


def cpu_name():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main():
    repo = pathlib.Path(__file__).resolve().parents[2]
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", repo / "target"))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--refs", type=int, default=1000)
    ap.add_argument("--queries", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cli", default=os.environ.get("FASTSLOW_CLI", target / "release" / "fastslow"))
    ap.add_argument("--no-scipy", action="store_true", help="skip SciPy even if installed")
    args = ap.parse_args()

    rng = np.random.default_rng(20240)
    d = fastslow.DESCRIPTOR_LEN
    ref = rng.standard_normal((args.refs, d))
    qry = rng.standard_normal((args.queries, d))
    pairs = args.refs * args.queries
    rows = []

    t_py, got = best_of(args.repeat, lambda: fastslow.distances(ref, qry))
    rows.append(("fastslow.distances (Python)", t_py, 0.0))

    cli = pathlib.Path(args.cli)
    if cli.is_file():
        with tempfile.TemporaryDirectory() as tmp:
            tmp = pathlib.Path(tmp)
            np.save(tmp / "r.npy", ref)
            np.save(tmp / "q.npy", qry)
            cmd = [str(cli), "vpr", "distances", "--reference", str(tmp / "r.npy"),
                   "--query", str(tmp / "q.npy"), "--out", str(tmp / "d.npy")]
            t_cli, _ = best_of(args.repeat, lambda: subprocess.run(cmd, check=True))
            from_cli = np.load(tmp / "d.npy")
        rows.append(("fastslow vpr distances (CLI, .npy in and out)", t_cli,
                     float(np.max(np.abs(from_cli - got)))))
    else:
        print(f"(no CLI at {cli}: its row is left out)")

    if not args.no_scipy:
        try:
            from scipy.spatial.distance import cdist
        except ImportError:
            cdist = None
            print("(SciPy not installed: its row is left out)")
        if cdist is not None:
            t_sp, sp = best_of(args.repeat, lambda: cdist(ref, qry, metric="cityblock") / d)
            rows.append(('scipy cdist(metric="cityblock") / d', t_sp,
                         float(np.max(np.abs(sp - got)))))

    def per_call_us(f, n=20_000):
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        return (time.perf_counter() - t0) / n * 1e6

    one_r, one_q = ref[:1].copy(), qry[:1].copy()
    tiny_r, tiny_q = ref[:1, :1].copy(), qry[:1, :1].copy()
    call_us = per_call_us(lambda: fastslow.distances(one_r, one_q))
    numpy_us = per_call_us(lambda: np.mean(np.abs(one_r - one_q)))
    tiny_us = per_call_us(lambda: fastslow.distances(tiny_r, tiny_q))

    print(f"{args.refs} references x {args.queries} queries x {d} float64, best of "
          f"{args.repeat}; {cpu_name()}, {os.cpu_count()} cores, kernel {fastslow.KERNEL}\n")
    print("| method | wall time | comparisons/s | max abs difference from fastslow.distances |")
    print("|---|---|---|---|")
    for name, t, diff in rows:
        print(f"| {name} | {t * 1e3:.1f} ms | {pairs / t / 1e6:.2f} M | {diff:.1e} |")
    print(f"\none call of fastslow.distances on 1 x 1 descriptors of {d} values: {call_us:.2f} µs "
          f"(numpy mean(abs(r - q)) on the same pair: {numpy_us:.2f} µs); "
          f"on 1 x 1 of 1 value (the fixed cost of a call): {tiny_us:.2f} µs")


if __name__ == "__main__":
    main()
