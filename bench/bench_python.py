#!/usr/bin/env python3
"""The Python module's vectorised calls against a Python loop of single calls and against the C++ loop.

For a million inputs: the vectorised call (best of 5), a Python loop of single calls (the natural code,
``[s.inverse(dm.Pose(*p)) for p in poses]``, timed on 50 000 and given per call), and the same checked call
in a C++ loop (bench/bench_loops.cpp, run here through the benchmark binary, in the same session). Prints
per-element times and the ratios. The vectorised calls use every core for large arrays (the C++ loop one).

    PYTHONPATH=build/release/python python3 bench/bench_python.py --cpp-bench build/release/bench/dishmotion_bench
"""

import argparse
import json
import os
import subprocess
import tempfile
import time

import numpy as np

import dishmotion as dm

N = 1_000_000
LOOP = 50_000


def best_of(f, repeat=5):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t)
    return best


def cpp_times(binary):
    if not binary:
        return {}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "loops.json")
        subprocess.run([binary, "--benchmark_filter=BM_Loop_", f"--benchmark_out={path}",
                        "--benchmark_out_format=json", "--benchmark_repetitions=3",
                        "--benchmark_report_aggregates_only=true"], capture_output=True, text=True, check=True)
        with open(path) as f:
            results = json.load(f)["benchmarks"]
    out = {}
    for b in results:
        if b.get("aggregate_name") == "mean":
            out[b["run_name"]] = b["real_time"]  # ns
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cpp-bench", help="the dishmotion_bench binary, for the C++ loops")
    args = parser.parse_args()

    s = dm.medicina_subreflector()
    rng = np.random.default_rng(1)
    lim = np.array([0.07, 0.07, 0.07, np.radians(5.0), np.radians(5.0)])
    poses = rng.uniform(-1.0, 1.0, (N, 5)) * lim * 0.4
    mount = dm.rpa_xy_mount()
    az, el = rng.uniform(0, 2 * np.pi, N), rng.uniform(0.4, 1.5, N)

    rows = []
    for model in ("exact", "linear"):
        vec = best_of(lambda: s.inverse_many(poses, model=model)) / N
        sub = poses[:LOOP]
        t = time.perf_counter()
        _ = np.array([s.inverse(dm.Pose(*p), model=model) for p in sub])
        loop = (time.perf_counter() - t) / LOOP
        rows.append((f"subreflector inverse ({model}), 1 M poses", vec, loop, f"BM_Loop_CheckedInverse_{model.title()}"))
    vec = best_of(lambda: mount.evaluate(az, el)) / N
    t = time.perf_counter()
    _ = [mount.inverse(a, e) for a, e in zip(az[:LOOP], el[:LOOP])]
    loop = (time.perf_counter() - t) / LOOP
    rows.append(("XY mount sky → axes, lengths, partials, 1 M directions", vec, loop, "BM_Loop_XyEvaluate_WithAngles"))
    readings = s.inverse_many(poses[:200_000])
    vec = best_of(lambda: s.forward_many(readings), 1) / len(readings)
    t = time.perf_counter()
    for r in readings[:5000]:
        s.forward(r)
    loop = (time.perf_counter() - t) / 5000
    rows.append(("subreflector forward (exact), 200 k readings", vec, loop, None))

    cpp = cpp_times(args.cpp_bench)
    if "BM_Loop_InverseMany_Exact" in cpp:
        print(f"C++ batch Subreflector::inverse_many, exact, one core: {cpp['BM_Loop_InverseMany_Exact'] / 1024:.1f} ns "
              "per pose")
    print(f"{'call':<58} {'vectorised':>11} {'Python loop':>12} {'ratio':>7} {'C++ loop':>9} {'vec/C++':>8}")
    for name, v, l, key in rows:
        c = cpp.get(key) if key else None
        cs = f"{c:7.1f} ns" if c else "      —  "
        rs = f"{v * 1e9 / c:7.2f}" if c else "     —"
        print(f"{name:<58} {v * 1e9:8.1f} ns {l * 1e9:9.0f} ns {l / v:6.1f}x {cs} {rs}")


if __name__ == "__main__":
    main()
