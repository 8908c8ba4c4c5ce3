"""Wall time of one study part with `--engine local` against `--engine ray`, in one run.

    python bench/ray_scaling.py [--seeds 0-9] [--episodes 600]      # or: make bench-ray

Runs the maze study's part (`study maze`: DQN without MSR and with η = 0.5, 1, 2, 4, 8, so six
agents per seed) three ways into fresh folders, timing each command as a user runs it (a new
process, Ray's start and stop included): local (one batch, one process, one core), and on a
local Ray instance (one CPU per core) as one chunk per core and as one chunk per seed. Checks
that every way gives the same record table byte for byte, and prints a Markdown table and one
JSON line with every figure. The ratio is what the second core buys after Ray's overhead: a
batch of fewer agents runs fewer agent-steps per second (the lockstep trainer amortises its
per-step work over the batch), and Ray's start, task scheduling and the merge cost seconds.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from msr_tutorial.__main__ import parse_seeds


def run(out: Path, seeds: str, episodes: int, extra: list[str]) -> float:
    cmd = [sys.executable, "-m", "msr_tutorial", "study", "maze", "--seeds", seeds, "--episodes", str(episodes),
           "--eval-episodes", "0", "--no-progress", "--out", str(out), *extra]
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--episodes", type=int, default=600)
    args = ap.parse_args(argv)
    n_seeds, cpus = len(parse_seeds(args.seeds)), os.cpu_count()
    ways = {"local": [],
            f"ray, {cpus} chunks": ["--engine", "ray"],  # the default: one chunk per CPU
            "ray, one chunk per seed": ["--engine", "ray", "--chunk-seeds", "1"]}
    times, tables = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for way, extra in ways.items():
            out = Path(tmp) / way.replace(" ", "_").replace(",", "")
            times[way] = run(out, args.seeds, args.episodes, extra)
            tables[way] = gzip.decompress((out / "eta_sweep" / "records.csv.gz").read_bytes())
    same = all(t == tables["local"] for t in tables.values())
    agents = 6 * n_seeds
    print(f"maze study part eta_sweep: {agents} agents x {args.episodes} episodes, {cpus} cores (Ray: {cpus} CPUs); "
          f"record tables identical: {same}\n")
    print("| engine | wall time (s) | speed-up vs local |\n|---|---:|---:|")
    for way, t in times.items():
        print(f"| {way} | {t:.1f} | {times['local'] / t:.2f}x |")
    print(json.dumps({"agents": agents, "episodes": args.episodes, "cores": cpus,
                      "wall_s": {w: round(t, 2) for w, t in times.items()}, "identical": same}))
    if not same:
        sys.exit("the record tables differ between engines")


if __name__ == "__main__":
    main()
