"""Where a training step's time goes: torch ops (torch.profiler) and Python functions (cProfile).

    python bench/profile_step.py --env lunar --agents 10     # the hot loop of the LunarLander batch
    python bench/profile_step.py --env uav --agents 60

Runs the real `Trainer.step` past learning_starts (every profiled step trains), with the
same settings as bench/throughput.py (the env's study preset, its network included).
bench/PROFILE.md records its output before and after the speed work.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import pstats
import time

import torch
from torch.profiler import ProfilerActivity, profile

import msr_tutorial  # noqa: F401
from msr_tutorial.config import Config
from msr_tutorial.train import Trainer

ENVS = ("maze", "uav", "lunar")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="lunar", choices=ENVS)
    parser.add_argument("--agents", type=int, default=10)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--rows", type=int, default=12, help="rows of each table")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = parser.parse_args()

    config = Config.for_env(args.env, seeds=tuple(range(args.agents)), episodes=10**9, msr=True,
                            learning_starts=500, eps_decay_steps=500, checkpoint_every=0, threads=args.threads)
    trainer = Trainer(config)
    try:  # the trainer's own torch settings (threads, denormals), where it has them
        from msr_tutorial.train import torch_settings
        settings = torch_settings(args.threads)
    except ImportError:
        torch.set_num_threads(args.threads)
        settings = contextlib.nullcontext()
    with settings:
        while trainer.global_step < 1500:
            trainer.step()
        t = time.perf_counter()
        for _ in range(args.steps):
            trainer.step()
        rate = args.agents * args.steps / (time.perf_counter() - t)
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(args.steps // 4):
                trainer.step()
        py = cProfile.Profile()
        py.enable()
        for _ in range(args.steps // 4):
            trainer.step()
        py.disable()

    print(f"{args.env}, N={args.agents}, torch threads {args.threads}: "
          f"{rate:,.0f} agent-steps/s, {1e6 * args.agents / rate:,.0f} us per lockstep step\n")
    print("torch ops by self CPU time (torch.profiler):")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=args.rows))
    out = io.StringIO()
    pstats.Stats(py, stream=out).sort_stats("tottime").print_stats(args.rows)
    print("Python functions by own time (cProfile, which slows Python code down):")
    print(out.getvalue().split("\n", 6)[-1].strip("\n"))


if __name__ == "__main__":
    main()
