"""Throughput of the lockstep trainer against Stable-Baselines3's DQN, in one run on one machine.

    python bench/throughput.py [--quick]        # or: make bench

What one agent-step is, for both: env step + ε-greedy act + (ours: MSR) + replay store + one
gradient step on a minibatch of 32 (train_freq 1, gradient_steps 1), with the same layer
sizes, γ, learning rate, buffer size and learning_starts. Both run with the same number of
torch threads. After a warm-up (past learning_starts, so every timed step trains) each
setting is timed several times; the table reports the median. The machine's float32 matmul
peak (a large `torch.mm`) and the model's FLOPs per agent-step give the share of that peak
the trainer reaches. The last line printed is one JSON object with every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import torch

import msr_tutorial  # noqa: F401  (registers the envs)
from msr_tutorial.train import Config, Trainer, torch_settings

# The maze stands in for msr_tutorial/UAVSearch-v0 until that env exists.
SETTINGS = [("maze", 1), ("maze", 10), ("maze", 60), ("lunar", 1), ("lunar", 10)]
HIDDEN = {"maze": (64, 64), "lunar": (128, 128)}
ENV_IDS = {"maze": "msr_tutorial/GridMaze-v0", "lunar": "LunarLander-v3"}
LEARNING_STARTS = 500


def config(env: str, n: int) -> Config:
    return Config.for_env(env, seeds=tuple(range(n)), episodes=10**9, hidden=HIDDEN[env], msr=True,
                          learning_starts=LEARNING_STARTS, checkpoint_every=0, threads=THREADS)


def time_ours(env: str, n: int, steps: int, repeats: int) -> list[float]:
    """Agent-steps/s of `repeats` timed blocks of `steps` lockstep steps, N agents."""
    trainer = Trainer(config(env, n))
    rates = []
    with torch_settings(THREADS):  # what Trainer.run uses
        while trainer.global_step < LEARNING_STARTS + 200:  # warm-up: every timed step trains
            trainer.step()
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(steps):
                trainer.step()
            rates.append(n * steps / (time.perf_counter() - t))
    return rates


def time_sb3(env: str, steps: int, repeats: int) -> list[float]:
    """Env-steps/s of SB3's DQN with the same settings (one agent)."""
    import gymnasium as gym
    from stable_baselines3 import DQN

    c = config(env, 1)
    model = DQN("MlpPolicy", gym.make(ENV_IDS[env]), learning_rate=c.lr, buffer_size=c.buffer_size,
                learning_starts=LEARNING_STARTS, batch_size=c.batch_size, gamma=c.gamma, train_freq=1,
                gradient_steps=1, target_update_interval=c.target_update_interval,
                exploration_initial_eps=c.eps_start, exploration_final_eps=c.eps_end,
                policy_kwargs={"net_arch": list(c.hidden)}, device="cpu", seed=0, verbose=0)
    torch.set_num_threads(THREADS)
    model.learn(LEARNING_STARTS + 200)
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        rates.append(steps / (time.perf_counter() - t))
    return rates


def matmul_peak(repeats: int = 5, size: int = 2048) -> float:
    """Float32 GFLOP/s of a large torch.mm with THREADS threads (the best of `repeats`)."""
    torch.set_num_threads(THREADS)
    a, b = torch.randn(size, size), torch.randn(size, size)
    torch.mm(a, b)
    best = min(_timed(lambda: torch.mm(a, b)) for _ in range(repeats))
    return 2 * size**3 / best / 1e9


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def flops_per_agent_step(env: str, obs_dim: int, n_actions: int, batch: int = 32) -> float:
    """Multiply-adds ×2 of one agent-step: act (1 forward), target forward, online forward and
    backward (2× forward) on the minibatch: (1 + 4·batch) forwards."""
    sizes = [obs_dim, *HIDDEN[env], n_actions]
    forward = sum(2 * i * o for i, o in zip(sizes[:-1], sizes[1:]))
    return forward * (1 + 4 * batch)


def main() -> None:
    global THREADS
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short timings (under 3 minutes)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads for both trainers (default 1)")
    parser.add_argument("--no-peer", action="store_true", help="skip Stable-Baselines3")
    args = parser.parse_args()
    THREADS = args.threads
    steps, repeats = (300, 3) if args.quick else (1500, 5)

    peak = matmul_peak()
    results = []
    peer = {}
    for env, n in SETTINGS:
        ours = statistics.median(time_ours(env, n, steps if n > 1 else 2 * steps, repeats))
        if env not in peer and not args.no_peer:
            peer[env] = statistics.median(time_sb3(env, steps, repeats))
        trainer = Trainer(config(env, 1))
        flops = flops_per_agent_step(env, trainer.obs_dim, trainer.n_actions)
        results.append({"env": env, "n_agents": n, "ours_agent_steps_per_s": round(ours, 1),
                        "sb3_steps_per_s": round(peer[env], 1) if env in peer else None,
                        "ratio": round(ours / peer[env], 2) if env in peer else None,
                        "gflops": round(ours * flops / 1e9, 3),
                        "share_of_peak": round(ours * flops / 1e9 / peak, 4)})
        print(f"  measured {env} N={n}: {ours:,.0f} agent-steps/s", file=sys.stderr, flush=True)

    machine = f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, {THREADS} thread(s)"
    print(f"\nThroughput (agent-steps/s; median of {repeats} x {steps} steps) on {machine}")
    print(f"float32 matmul peak: {peak:.1f} GFLOP/s\n")
    print(f"{'env':6} {'N':>3} {'ours':>10} {'SB3 DQN':>9} {'ratio':>7} {'GFLOP/s':>8} {'of peak':>8}")
    for r in results:
        sb3 = f"{r['sb3_steps_per_s']:,.0f}" if r["sb3_steps_per_s"] else "-"
        ratio = f"{r['ratio']:.1f}x" if r["ratio"] else "-"
        print(f"{r['env']:6} {r['n_agents']:>3} {r['ours_agent_steps_per_s']:>10,.0f} {sb3:>9} {ratio:>7} "
              f"{r['gflops']:>8.2f} {r['share_of_peak']:>8.1%}")
    print(json.dumps({"machine": machine, "matmul_peak_gflops": round(peak, 1), "steps": steps,
                      "repeats": repeats, "results": results}))


THREADS = 1

if __name__ == "__main__":
    main()
