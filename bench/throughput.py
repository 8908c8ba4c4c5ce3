"""Throughput of the lockstep trainer against Stable-Baselines3's DQN, in one run on one machine.

    python bench/throughput.py [--quick]        # or: make bench

What one agent-step is, for both: env step + ε-greedy act + (ours: MSR) + replay store + one
gradient step on a minibatch of 32 (train_freq 1, gradient_steps 1), with the same layer
sizes, γ, learning rate, buffer size and learning_starts. Both run with the same number of
torch threads. After a warm-up (past learning_starts, so every timed step trains, and past
the ε decay, so every step also runs the greedy forward: the steady state of most of a run)
each setting is timed several times; the table reports the median. The machine's float32 matmul
peak (a large `torch.mm`) and the model's FLOPs per agent-step give the share of that peak
the trainer reaches. The last line printed is one JSON object with every figure.

    python bench/throughput.py --quick --kernels native,compatible

compares kernel settings (msr_tutorial.kernels: `MSR_KERNELS`, which must be set before torch
starts): our trainer alone, each setting in its own process, the settings taken in turn twice
(so that both see the same load), the better round of each; the table gives the ratio to the first.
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
from msr_tutorial.config import Config
from msr_tutorial.kernels import in_force
from msr_tutorial.train import Trainer, torch_settings

SETTINGS = [("uav", 1), ("uav", 10), ("uav", 60), ("lunar", 1), ("lunar", 10)]
ENV_IDS = {"uav": "msr_tutorial/UAVSearch-v0", "lunar": "LunarLander-v3"}
HIDDEN = {env: Config.for_env(env).hidden for env in ENV_IDS}
"""The network the studies use: each env's preset (64×64 for both)."""
LEARNING_STARTS = 500


def config(env: str, n: int) -> Config:
    """The env's study preset, shortened: learning and the ε decay end after LEARNING_STARTS."""
    # episodes: more than any timing reaches (the run never ends), and few enough that the trainer
    # accepts it: it checks that the record table of `episodes` rows an agent fits the memory
    return Config.for_env(env, seeds=tuple(range(n)), episodes=10_000, hidden=HIDDEN[env], msr=True,
                          learning_starts=LEARNING_STARTS, eps_decay_steps=LEARNING_STARTS, checkpoint_every=0,
                          threads=THREADS)


def time_ours(env: str, n: int, steps: int, repeats: int) -> list[float]:
    """Agent-steps/s of `repeats` timed blocks of `steps` lockstep steps, N agents."""
    trainer = Trainer(config(env, n))
    rates = []
    with torch_settings(trainer.config.threads):  # what Trainer.run uses
        while trainer.global_step < LEARNING_STARTS + 200:  # warm-up: every timed step trains
            trainer.step()
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(steps):
                trainer.step()
            rates.append(n * steps / (time.perf_counter() - t))
    return rates


def time_sb3(env: str, steps: int, repeats: int, threads: int) -> list[float]:
    """Env-steps/s of SB3's DQN with the same settings (one agent)."""
    import gymnasium as gym
    from stable_baselines3 import DQN

    c = config(env, 1)
    model = DQN("MlpPolicy", gym.make(ENV_IDS[env]), learning_rate=c.lr, buffer_size=c.buffer_size,
                learning_starts=LEARNING_STARTS, batch_size=c.batch_size, gamma=c.gamma, train_freq=1,
                gradient_steps=1, target_update_interval=c.target_update_interval,
                exploration_initial_eps=c.eps_start, exploration_final_eps=c.eps_end, exploration_fraction=1e-3,
                policy_kwargs={"net_arch": list(c.hidden)}, device="cpu", seed=0, verbose=0)
    torch.set_num_threads(threads)
    model.learn(LEARNING_STARTS + 200)
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        rates.append(steps / (time.perf_counter() - t))
    return rates


def matmul_peak(threads: int, repeats: int = 5, size: int = 2048) -> float:
    """Float32 GFLOP/s of a large torch.mm with `threads` threads (the best of `repeats`)."""
    torch.set_num_threads(threads)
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


def compare_kernels(names: list[str], quick: bool, threads: int, rounds: int = 2) -> None:
    """Our trainer's throughput under each kernel setting, one process each, in turn `rounds` times."""
    import subprocess

    from msr_tutorial.kernels import ENV_VAR, SETTINGS, describe

    unknown = [n for n in names if n not in SETTINGS]
    if unknown:
        sys.exit(f"--kernels: {', '.join(unknown)} is not a setting; use names of {', '.join(SETTINGS)}")
    best: dict[str, dict] = {}
    for _ in range(rounds):
        for name in names:
            args = [sys.executable, __file__, "--no-peer", "--threads", str(threads)] + ["--quick"] * quick
            done = subprocess.run(args, env={**os.environ, ENV_VAR: name}, capture_output=True, text=True)
            if done.returncode:
                sys.exit(f"--kernels: the run with {ENV_VAR}={name} failed: {done.stderr.strip().splitlines()[-1:]}")
            run = json.loads(done.stdout.strip().splitlines()[-1])
            print(f"  measured {name} ({describe(run['kernels'])})", file=sys.stderr, flush=True)
            for r in run["results"]:
                key = (r["env"], r["n_agents"])
                kept = best.setdefault(name, {"kernels": run["kernels"], "rates": {}})["rates"]
                kept[key] = max(kept.get(key, 0.0), r["ours_agent_steps_per_s"])
    first = names[0]
    print(f"\nOur trainer's agent-steps/s by kernel setting (the better of {rounds} rounds; ratio to {first})")
    for name in names:
        print(f"  {name}: {describe(best[name]['kernels'])}")
    print(f"{'env':6} {'N':>3} " + " ".join(f"{n:>11}" for n in names) + " " + " ".join(
        f"{n + '/' + first:>20}" for n in names[1:]))
    ratios = {}
    for key in best[first]["rates"]:
        rates = [best[n]["rates"][key] for n in names]
        ratios[f"{key[0]}_{key[1]}"] = [round(r / rates[0], 3) for r in rates[1:]]
        print(f"{key[0]:6} {key[1]:>3} " + " ".join(f"{r:>11,.0f}" for r in rates) + " " + " ".join(
            f"{r / rates[0]:>20.2f}" for r in rates[1:]))
    print(json.dumps({"settings": {n: {"kernels": best[n]["kernels"], "rates": {f"{k[0]}_{k[1]}": v for k, v in
                                                                                best[n]["rates"].items()}}
                                   for n in names}, "ratios_to_first": ratios, "rounds": rounds}))


def main() -> None:
    global THREADS  # noqa: PLW0603
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short timings (under 3 minutes)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads for our trainer (default 1)")
    parser.add_argument("--no-peer", action="store_true", help="skip Stable-Baselines3")
    parser.add_argument("--kernels", metavar="A,B", default=None,
                        help="compare kernel settings (e.g. native,compatible): our trainer only, a process each")
    args = parser.parse_args()
    if args.kernels:
        compare_kernels(args.kernels.split(","), args.quick, args.threads)
        return
    THREADS = args.threads
    steps, repeats = (300, 3) if args.quick else (1500, 5)

    peaks = {t: matmul_peak(t) for t in sorted({1, min(2, os.cpu_count() or 1)})}
    results = []
    peer = {}
    for env, n in SETTINGS:
        if env not in peer and not args.no_peer:  # SB3 at its best thread count
            peer[env] = max((statistics.median(time_sb3(env, steps, repeats, t)), t) for t in peaks)
        trainer = Trainer(config(env, n))
        threads = trainer.config.threads
        ours = statistics.median(time_ours(env, n, steps if n > 1 else 2 * steps, repeats))
        flops = flops_per_agent_step(env, trainer.obs_dim, trainer.n_actions)
        sb3, sb3_threads = peer.get(env, (None, None))
        results.append({"env": env, "n_agents": n, "threads": threads, "ours_agent_steps_per_s": round(ours, 1),
                        "sb3_steps_per_s": round(sb3, 1) if sb3 else None, "sb3_threads": sb3_threads,
                        "ratio": round(ours / sb3, 2) if sb3 else None, "gflops": round(ours * flops / 1e9, 3),
                        "share_of_peak": round(ours * flops / 1e9 / peaks[min(threads, max(peaks))], 4)})
        print(f"  measured {env} N={n}: {ours:,.0f} agent-steps/s", file=sys.stderr, flush=True)

    machine = f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}"
    print(f"\nThroughput (agent-steps/s; median of {repeats} x {steps} steps) on {machine}")
    print("float32 matmul peak: " + ", ".join(f"{p:.0f} GFLOP/s with {t} thread(s)" for t, p in peaks.items()) + "\n")
    print(f"{'env':6} {'N':>3} {'thr':>3} {'ours':>9} {'SB3 DQN':>9} {'ratio':>7} {'GFLOP/s':>8} {'of peak':>8}")
    for r in results:
        sb3 = f"{r['sb3_steps_per_s']:,.0f}" if r["sb3_steps_per_s"] else "-"
        ratio = f"{r['ratio']:.1f}x" if r["ratio"] else "-"
        print(f"{r['env']:6} {r['n_agents']:>3} {r['threads']:>3} {r['ours_agent_steps_per_s']:>9,.0f} {sb3:>9} "
              f"{ratio:>7} {r['gflops']:>8.2f} {r['share_of_peak']:>8.1%}")
    print("(ours: N agents in one lockstep batch, agent-steps/s in total; SB3: one agent; ratio = ours / SB3)")
    print(json.dumps({"machine": machine, "kernels": in_force(),
                      "matmul_peak_gflops": {str(t): round(p, 1) for t, p in peaks.items()},
                      "steps": steps, "repeats": repeats, "results": results}))

THREADS = 1

if __name__ == "__main__":
    main()
