#!/usr/bin/python3
"""The paper preset's window, persona-bench against an eager PyTorch baseline, side by side in one run.

Interleaves --rounds rounds of four runs (persona-bench --config=paper in
fp32 and bf16, tools/bench/eager_baseline.py in fp32 and bf16), each
measuring --windows windows after a warm-up, so machine noise hits both
sides alike. Both sides use two intra-op threads and one BLAS thread (the
server's default, and the faster setting for eager PyTorch too: with two
OpenBLAS threads under two OpenMP threads its fp32 window takes 2.6x as
long). Prints a table of the median seconds per window and per second of a
quality stream (96 new frames per window), the speed-ups, and one JSON line.

  scripts/bench_vs_eager.py [--build_dir=build] [--rounds=3] [--windows=3]

Needs PyTorch for /usr/bin/python3 (Debian's python3-torch, the same 1.13
as the project's libtorch; scripts/packages/bench.txt). Run it on an
otherwise idle machine.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def last_json(command, env):
    run = subprocess.run(command, env=env, capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"bench_vs_eager: {' '.join(command)} failed ({run.returncode}):\n{run.stderr[-2000:]}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--build_dir", default=os.path.join(ROOT, "build"))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--windows", type=int, default=3)
    args = parser.parse_args()
    bench = os.path.join(args.build_dir, "bin", "persona-bench")
    if not os.access(bench, os.X_OK):
        sys.exit(f"bench_vs_eager: no {bench}: build the project first")
    if subprocess.run([sys.executable, "-c", "import torch"], capture_output=True).returncode != 0:
        sys.exit("bench_vs_eager: PyTorch is missing for this Python "
                 "(Debian: scripts/install_deps.sh bench, which installs python3-torch)")
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE", OPENBLAS_NUM_THREADS="1")
    eager = os.path.join(ROOT, "tools", "bench", "eager_baseline.py")
    runs = {
        ("persona", "fp32"): [bench, "--config=paper", "--threads=2", "--blas_threads=1", "--precision=fp32"],
        ("persona", "bf16"): [bench, "--config=paper", "--threads=2", "--blas_threads=1", "--precision=bf16"],
        ("eager", "fp32"): [sys.executable, eager, "--threads=2", "--precision=fp32"],
        ("eager", "bf16"): [sys.executable, eager, "--threads=2", "--precision=bf16"],
    }
    seconds = {key: [] for key in runs}
    for round_index in range(args.rounds):
        for key, command in runs.items():
            result = last_json(command + [f"--windows={args.windows}", "--json"] if key[0] == "persona"
                               else command + [f"--windows={args.windows}"], env)
            seconds[key].append(result["window_seconds_median"])
            print(f"round {round_index + 1}: {key[0]} {key[1]} {result['window_seconds_median']:.3f} s/window",
                  file=sys.stderr)
    median = {key: statistics.median(values) for key, values in seconds.items()}
    hop_seconds = 96 / 30.0
    print("| run | precision | window (s, median of rounds) | per stream second (s) |")
    print("|---|---|---|---|")
    for (side, precision), value in median.items():
        print(f"| {side} | {precision} | {value:.3f} | {value / hop_seconds:.3f} |")
    ratios = {
        "persona_bf16_vs_eager_fp32": median[("eager", "fp32")] / median[("persona", "bf16")],
        "persona_bf16_vs_eager_bf16": median[("eager", "bf16")] / median[("persona", "bf16")],
        "persona_fp32_vs_eager_fp32": median[("eager", "fp32")] / median[("persona", "fp32")],
    }
    for name, ratio in ratios.items():
        print(f"{name}: {ratio:.2f}x")
    print(json.dumps({"bench": "vs_eager", "rounds": args.rounds, "windows": args.windows,
                      "window_seconds": {f"{side}_{precision}": value for (side, precision), value in median.items()},
                      "per_stream_second": {f"{side}_{precision}": value / hop_seconds
                                            for (side, precision), value in median.items()},
                      "ratios": ratios}))


if __name__ == "__main__":
    main()
