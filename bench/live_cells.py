"""Whether splitting a batch over two processes shortens what a student waits for: each live
training cell of the notebooks (its full-mode config) and the η playground's default batch, trained
in this process (`Trainer`, as a notebook kernel does without `jobs`) and with `SplitTrainer(config,
jobs=2)` (half the seeds in a helper process), the helper cold (started for the timing, its imports
of about 4 s included, as on a kernel's first run) and warm (started by `split.warm_up` a while
before). This process's imports are paid before (a kernel has them). Rounds alternate the ways;
each way's best is reported, and the tables are checked to be the same.

    python bench/live_cells.py [--rounds 2] [--only NAME]
"""

import argparse
import time
from dataclasses import replace

import pandas as pd

from msr_tutorial import Config, split
from msr_tutorial.train import Trainer
from msr_tutorial.widgets import playground_config

CELLS = {
    "00 live training (maze, 8 agents x 500)": Config(env="maze", algo="dqn", seeds=(0, 1, 2, 3), episodes=500,
                                                     msr=True, eta=(2.0,), baseline=True),
    "01 live training (maze, 6 agents x 500)": Config(env="maze", algo="dqn", seeds=(0, 1, 2), episodes=500,
                                                     msr=True, eta=(2.0,), baseline=True),
    "02 eta playground (maze, 15 agents x 400)": playground_config((2.0, 8.0)),
    "03 live run (lunar, 4 agents x 300)": Config.for_env("lunar", seeds=(0, 1), msr=True, eta=(5.0,), baseline=True,
                                                         episodes=300, learning_starts=10_000),
    "04a live run (uav, 4 agents x 1500)": Config.for_env("uav", algo="dqn", seeds=(0, 1), msr=True, eta=(2.0,),
                                                         baseline=True, episodes=1500, eval_every=2500,
                                                         eval_episodes=20),
}


WAYS = ("one process", "two processes, helper cold", "two processes, helper warm")


def one_process(config):
    start = time.perf_counter()
    table = Trainer(config).run(progress=False)
    return time.perf_counter() - start, table


def two_processes(config, warm: bool):
    split.shut_down()
    if warm:  # a helper that has done its imports (`split.warm_up` a while before): one tiny batch first
        split.SplitTrainer(replace(config, seeds=(0, 1), episodes=1), 2).run(progress=False)
    start = time.perf_counter()  # cold: the helper's imports count, as on a kernel's first run
    table = split.SplitTrainer(config, 2).run(progress=False)
    return time.perf_counter() - start, table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--only", default=None, help="time only the cells whose name contains this")
    args = parser.parse_args()
    rows = []
    for name, config in CELLS.items():
        if args.only and args.only not in name:
            continue
        best = dict.fromkeys(WAYS, float("inf"))
        for k in range(args.rounds):
            times = {}
            for way in WAYS:
                times[way], table = one_process(config) if way == "one process" else \
                    two_processes(config, warm=way.endswith("warm"))
                if way == "one process":
                    first = table
                pd.testing.assert_frame_equal(table, first)
                best[way] = min(best[way], times[way])
            print(f"{name}, round {k + 1}: " + ", ".join(f"{w} {t:.1f} s" for w, t in times.items()), flush=True)
        rows.append({"cell": name, **best})
    print("| cell | " + " | ".join(f"{w} (s)" for w in WAYS) + " |\n|---|" + "---:|" * len(WAYS))
    for r in rows:
        one = r["one process"]
        print(f"| {r['cell']} | {one:.1f} | " + " | ".join(f"{r[w]:.1f} ({one / r[w]:.2f}x)" for w in WAYS[1:]) + " |")


if __name__ == "__main__":
    main()
