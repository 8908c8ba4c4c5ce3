"""Whether two processes would shorten the η playground's wait: its default batch (maze, DQN, η = 2
and 8 and the baseline, 5 seeds, 400 episodes: 15 agents) as one `train` in a fresh process, against
the same seeds split into two fresh processes at once (seeds 0-2 and 3-4: 9 and 6 agents), and the
imports alone. Two rounds.

    python bench/playground_split.py
"""

import subprocess
import sys
import time

TRAIN = ("from dataclasses import replace; from msr_tutorial import train; "
         "from msr_tutorial.widgets import playground_config; "
         "train(replace(playground_config((2.0, 8.0)), seeds={seeds}), progress=False)")


def timed(*seed_sets) -> float:
    start = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", TRAIN.format(seeds=s)]) for s in seed_sets]
    for p in procs:
        if p.wait():
            sys.exit("a training process failed")
    return time.perf_counter() - start


def main() -> None:
    for k in range(2):
        one = timed((0, 1, 2, 3, 4))
        two = timed((0, 1, 2), (3, 4))
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import msr_tutorial.widgets"], check=True)
        imports = time.perf_counter() - start
        print(f"round {k + 1}: one process {one:.1f} s, two processes at once {two:.1f} s ({one / two:.2f}x), "
              f"the imports alone {imports:.1f} s", flush=True)


if __name__ == "__main__":
    main()
