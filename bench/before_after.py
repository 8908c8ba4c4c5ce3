"""The trainer's throughput at two commits, in one run on one machine: did a change slow it down?

    git worktree add /tmp/before COMMIT
    python bench/before_after.py /tmp/before .  [--env uav --agents 60 --steps 1500 --rounds 4]

Each round times both checkouts, in turn, each in a fresh process with that checkout first on
`sys.path` (so it imports that checkout's msr_tutorial): `bench/throughput.py`'s `time_ours`
(warm-up past learning_starts, then `--repeats` blocks of `--steps` lockstep steps of
`--agents` agents, agent-steps/s). Rounds alternate which checkout goes first, so that a change
in the machine's load falls on both. Reported: each checkout's median over all its blocks, the
ratio after / before with the range of the per-round ratios, and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent

CHILD = """
import json, sys
sys.path.insert(0, {checkout!r})
sys.path.insert(1, {bench!r})
import msr_tutorial
assert msr_tutorial.__file__.startswith({checkout!r}), msr_tutorial.__file__
from throughput import time_ours
print(json.dumps(time_ours({env!r}, {agents}, {steps}, {repeats})))
"""


def rates(checkout: Path, args) -> list[float]:
    code = CHILD.format(checkout=str(checkout), bench=str(BENCH), env=args.env, agents=args.agents,
                        steps=args.steps, repeats=args.repeats)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=checkout)
    if out.returncode != 0:
        sys.exit(f"the run at {checkout} failed: {out.stderr.strip().splitlines()[-1]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--env", default="uav")
    parser.add_argument("--agents", type=int, default=60)
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=4)
    args = parser.parse_args()
    checkouts = {"before": args.before.resolve(), "after": args.after.resolve()}
    for name, path in checkouts.items():
        if not (path / "msr_tutorial" / "__init__.py").is_file():
            sys.exit(f"{name}: {path} is not a checkout of msr-tutorial (no msr_tutorial/__init__.py)")
    got = {"before": [], "after": []}
    ratios = []
    for k in range(args.rounds):
        order = ("before", "after") if k % 2 == 0 else ("after", "before")
        this = {name: rates(checkouts[name], args) for name in order}
        for name, r in this.items():
            got[name] += r
        ratios.append(statistics.median(this["after"]) / statistics.median(this["before"]))
        print(f"round {k + 1}: before {statistics.median(this['before']):,.0f}, after "
              f"{statistics.median(this['after']):,.0f} agent-steps/s (ratio {ratios[-1]:.3f})", flush=True)
    median = {name: statistics.median(r) for name, r in got.items()}
    ratio = median["after"] / median["before"]
    print(f"{args.env}, {args.agents} agents: before {median['before']:,.0f}, after {median['after']:,.0f} "
          f"agent-steps/s; after / before = {ratio:.3f} (rounds {min(ratios):.3f}–{max(ratios):.3f})")
    print(json.dumps({"env": args.env, "agents": args.agents, "steps": args.steps, "rounds": args.rounds,
                      "before": str(checkouts["before"]), "after": str(checkouts["after"]),
                      "median_before": median["before"], "median_after": median["after"], "ratio": ratio,
                      "round_ratios": ratios, "rates": got}))


if __name__ == "__main__":
    main()
