"""What a study costs: small versions of the UAV and LunarLander studies run one part after another,
with `--jobs 2`, and on a local Ray instance, in one run.

    python bench/study_cost.py [--uav-episodes 1000] [--lunar-episodes 300] [--rounds 2]   # or: make bench-study

Each way is a fresh command as a user runs it (a new process; the parts' processes, or Ray's start
and stop, included), into a fresh folder:

- uav: `study uav --parts dqn,double,dqn_terminal,double_terminal --seeds 0-3` (4 parts: 8, 8, 4
  and 4 agents) for `--uav-episodes` episodes;
- lunar: `study lunar --seeds 0-1` (its 2 parts: 6 and 4 agents) for `--lunar-episodes` episodes.

Each way runs `--rounds` times, the ways in turn, and its fastest round counts (`rounds_s` in the
JSON line has them all). Work is counted as the agent-steps of the record tables (every agent's
recorded episodes; a batch also steps its finished agents until its slowest one is done, not
counted). Checks that every way writes the same record tables byte for byte, and prints a Markdown
table (wall time, agent-steps/s, the ratio against one after another) and one JSON line with every
figure.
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

WAYS = {"one after another (--jobs 1)": ["--jobs", "1"], "--jobs 2": ["--jobs", "2"],
        "--engine ray": ["--engine", "ray"]}


def studies(uav_episodes: int, lunar_episodes: int) -> dict:
    return {"uav": ["uav", "--parts", "dqn,double,dqn_terminal,double_terminal", "--seeds", "0-3", "--episodes",
                    str(uav_episodes)],
            "lunar": ["lunar", "--seeds", "0-1", "--episodes", str(lunar_episodes)]}


def run(out: Path, study: list[str], extra: list[str]) -> float:
    cmd = [sys.executable, "-m", "msr_tutorial", "study", *study, "--eval-episodes", "0", "--no-progress",
           "--out", str(out), *extra]
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def tables(out: Path) -> tuple[dict[str, bytes], int]:
    """({part folder: its record table's bytes}, the agent-steps in them)."""
    import pandas as pd

    paths = sorted(out.rglob("records.csv.gz"))
    found = {str(p.parent.relative_to(out)): gzip.decompress(p.read_bytes()) for p in paths}
    steps = sum(int(pd.read_csv(p)["steps"].sum()) for p in paths)
    return found, steps


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uav-episodes", type=int, default=1000)
    ap.add_argument("--lunar-episodes", type=int, default=300)
    ap.add_argument("--studies", default="uav,lunar", help="which of uav, lunar (comma-separated)")
    ap.add_argument("--rounds", type=int, default=2,
                    help="rounds of all ways in turn; each way's best round counts (this machine's speed drifts "
                         "by up to 2x over minutes: ways run in turn see the same drift)")
    args = ap.parse_args(argv)
    chosen = {k: v for k, v in studies(args.uav_episodes, args.lunar_episodes).items() if k in args.studies.split(",")}
    results, identical, first = {}, True, {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, study in chosen.items():
            for k in range(args.rounds):
                for way, extra in WAYS.items():
                    out = Path(tmp) / f"{name}_{extra[-1]}_{k}"
                    wall = run(out, study, extra)
                    found, steps = tables(out)
                    first.setdefault(name, found)
                    identical &= found == first[name]
                    best = results.get((name, way))
                    rounds = (best["rounds_s"] if best else []) + [round(wall, 1)]
                    if best is None or wall < best["wall_s"]:
                        best = results[(name, way)] = {"wall_s": round(wall, 1), "agent_steps": steps,
                                                       "agent_steps_per_s": round(steps / wall)}
                    best["rounds_s"] = rounds
                    print(f"{name}, {way}, round {k + 1}: {wall:.1f} s", file=sys.stderr, flush=True)
    print(f"{os.cpu_count()} cores; record tables identical across ways: {identical}\n")
    print("| study (small version) | way | wall time (s) | agent-steps/s | vs one after another |\n"
          "|---|---|---:|---:|---:|")
    for (name, way), r in results.items():
        base = results[(name, next(iter(WAYS)))]["wall_s"]
        r["ratio"] = round(base / r["wall_s"], 2)
        print(f"| {name}: {' '.join(chosen[name][1:])} | {way} | {r['wall_s']:.1f} | {r['agent_steps_per_s']:,} | "
              f"{r['ratio']:.2f}x |")
    print(json.dumps({"cores": os.cpu_count(), "identical": identical,
                      "results": {f"{n} | {w}": r for (n, w), r in results.items()}}))
    if not identical:
        sys.exit("the record tables differ between ways")


if __name__ == "__main__":
    main()
