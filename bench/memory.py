"""A training run's memory over time: the resident set and glibc's heap, every few thousand steps.

    python bench/memory.py                       # 6 LunarLander agents, greedy evaluations every 5000 steps
    python bench/memory.py --seeds 8 --steps 40000
    python bench/memory.py --env maze

Steps a `Trainer` (the env's preset, MSR η = 5 and its baseline on seeds 0..N-1, a small replay
buffer so that its pages do not hide a trend) and prints the RSS, the size of glibc's main heap
and how much of that heap is free (`malloc_info`), with the episodes so far. A heap that keeps
growing while most of it is free is fragmentation, not live data; see bench/PROFILE.md
("Memory") for the curves before and after the fix of the LunarLander study's growth.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import re
import tempfile
import time

import msr_tutorial  # noqa: F401
from msr_tutorial.config import Config
from msr_tutorial.train import Trainer, torch_settings


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024


def heap_mb() -> tuple[float, float]:
    """(size, free) of glibc's main arena in MB, from `malloc_info` (NaN off glibc)."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.fopen.restype, libc.fopen.argtypes = ctypes.c_void_p, [ctypes.c_char_p, ctypes.c_char_p]
        libc.fclose.argtypes = [ctypes.c_void_p]
        libc.malloc_info.argtypes = [ctypes.c_int, ctypes.c_void_p]
    except (OSError, AttributeError):
        return float("nan"), float("nan")
    with tempfile.NamedTemporaryFile("r", suffix=".xml") as tmp:
        f = libc.fopen(tmp.name.encode(), b"w")
        libc.malloc_info(0, f)
        libc.fclose(f)
        main = tmp.read().split("</heap>")[0]
    size = re.search(r'<system type="current" size="(\d+)"/>', main)
    free = re.search(r'<total type="rest" count="\d+" size="(\d+)"/>', main)
    return int(size.group(1)) / 2**20, int(free.group(1)) / 2**20


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="lunar")
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (two agents each)")
    p.add_argument("--steps", type=int, default=60_000)
    p.add_argument("--every", type=int, default=5000, help="print every this many global steps")
    p.add_argument("--eval-every", type=int, default=5000, help="greedy evaluation period (0: none)")
    a = p.parse_args()
    config = Config.for_env(a.env, seeds=tuple(range(a.seeds)), msr=True, eta=(5.0,), baseline=True,
                            episodes=10**6, eval_every=a.eval_every, eval_episodes=5, checkpoint_every=0,
                            buffer_size=5000)
    trainer = Trainer(config)
    print(f"{trainer.n_agents} agents, {a.env}, evaluation every {a.eval_every} steps, pid {os.getpid()}")
    start = time.process_time()
    with torch_settings(config.threads):
        for step in range(a.steps + 1):
            if step % a.every == 0:
                size, free = heap_mb()
                print(f"step {step:7d}  rss {rss_mb():7.1f} MB  heap {size:7.1f} MB  free in heap {free:6.1f} MB  "
                      f"episodes {int(trainer.episode_count.sum()):6d}  cpu {time.process_time() - start:5.0f} s",
                      flush=True)
            if step < a.steps:
                trainer.step()


if __name__ == "__main__":
    main()
