"""Greedy evaluation (ε = 0) of trained agents: the raw return of fresh episodes.

Training curves mix learning with exploration (ε > 0) and change as the agent learns; like most
of the literature, we also report each trained agent's greedy policy on 100 new episodes.
`evaluate_models` loads models saved by `train --save-model`, runs each for `episodes` episodes
with env seeds `seed, seed + 1, ...` (the same episodes for every agent, so agents are compared
on equal terms) and returns one row per episode with the environment's raw return. `success` is
the env's own `info["success"]` (maze, UAV); for LunarLander, which has none, it is "solved": a
return of at least 200.

`evaluate_agents` is the same greedy evaluation during training, in lockstep: every agent of a
running batch on one fixed set of held-out episodes (`TRAINING_EVAL_SEED`...), one row per agent
with its success rate, mean raw return, mean length and timeout rate (`EVALS_COLUMNS`): a measure
of learning speed that exploration (ε) does not cap.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from . import checks
from .records import frame, read_table, write_table

__all__ = ["EVAL_COLUMNS", "EVALS_COLUMNS", "SOLVED", "evaluate_models", "evaluate_agents", "epsilon_greedy",
           "greedy_q", "write_eval", "read_eval", "write_evals", "read_evals", "eval_summary"]

EVAL_COLUMNS = {"agent": str, "seed": int, "algo": str, "msr": bool, "eta": float, "eval_episode": int,
                "env_seed": int, "raw_return": float, "steps": int, "success": bool}
"""The evaluation table's columns and their types: one row per agent and evaluation episode."""
SOLVED = {"lunar": 200.0}
"""Return at or above which an episode counts as solved (Gymnasium's LunarLander threshold)."""

EVALS_COLUMNS = {"agent": str, "seed": int, "algo": str, "msr": bool, "eta": float, "global_step": int,
                 "episode": int, "success_rate": float, "mean_return": float, "mean_steps": float,
                 "timeout_rate": float}
"""The table of greedy evaluations during training: one row per agent and evaluation; `episode` is
the number of training episodes the agent had finished at `global_step`."""

EVAL_SEED = 1_000_000
"""First env seed of the final evaluation episodes: far from the seeds training resets with."""
TRAINING_EVAL_SEED = 2_000_000
"""First env seed of the evaluations during training (another block: the final ones stay unseen)."""


def evaluate_models(paths, episodes: int = 100, seed: int = EVAL_SEED, epsilon: float = 0.0) -> pd.DataFrame:
    """Run each saved model's greedy policy for `episodes` episodes; returns the evaluation table
    (`EVAL_COLUMNS`, one row per model and episode, in the order of `paths`). With `epsilon` > 0
    the policy is ε-greedy instead (`epsilon_greedy`): what a trained agent achieves while it
    still explores at that rate, e.g. at the ε a training schedule holds at a given episode.

    All models must come from the same env. The episodes of one model run side by side in
    `episodes` envs (`rollouts.rollout`, env k reset with seed `seed + k`), each until it ends;
    each step's Q-values are computed for the running envs' observations only.
    """
    from .checkpoints import load_model
    from .rollouts import rollout

    episodes = checks.count(episodes, "episodes")
    seed = checks.seed(seed)
    epsilon = checks.real(epsilon, "epsilon", 0, 1)
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("paths must name at least one model file (train --save-model makes them)")
    rows = []
    env_name = None
    for path in paths:
        dqn, spec, config = load_model(path)
        if env_name is not None and config.env != env_name:
            raise ValueError(f"all models must come from one env: {path} is {config.env!r}, not {env_name!r}")
        env_name = config.env
        env_seeds = range(seed, seed + episodes)
        runs = rollout(config.env, epsilon_greedy(dqn, epsilon, env_seeds), env_seeds, config.env_kwargs)
        ret = np.array([e.raw_return for e in runs])
        success = np.array([e.success for e in runs])
        if config.env in SOLVED:  # an env without its own success flag: solved episodes succeed
            success = ret >= SOLVED[config.env]
        rows += [{"agent": spec["agent"], "seed": spec["seed"], "algo": config.algo, "msr": spec["msr"],
                  "eta": spec["eta"], "eval_episode": k + 1, "env_seed": seed + k, "raw_return": ret[k],
                  "steps": e.steps, "success": success[k]} for k, e in enumerate(runs)]
    return frame(rows, EVAL_COLUMNS)


def epsilon_greedy(dqn, epsilon: float, seeds):
    """A saved one-agent DQN (as `load_model` gives) as a `rollout` policy: greedy, except that in
    env i a share `epsilon` of the actions is random, drawn from a generator seeded with seeds[i]
    (each env its own, so an episode depends only on its env's seed, not on the other envs).
    Q-values are computed for the running envs' observations only (a matmul over another number
    of rows can round differently); finished envs get action 0, which `rollout` ignores."""
    epsilon = checks.real(epsilon, "epsilon", 0, 1)
    rngs = [np.random.default_rng(checks.seed(s, "seeds")) for s in seeds]

    def policy(obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        actions = np.zeros(len(obs), np.int64)
        running = np.flatnonzero(active)
        q = greedy_q(dqn, obs[running])  # Q(s, ·) [running envs, n_actions]
        actions[running] = q.argmax(axis=1)
        for i in running:
            if rngs[i].random() < epsilon:
                actions[i] = rngs[i].integers(q.shape[1])
        return actions

    return policy


def evaluate_agents(trainer, agents, episodes: int, seed: int = TRAINING_EVAL_SEED, env=None) -> list[dict]:
    """Greedy (ε = 0) episodes of the trainer's `agents` (indices), all at once: `episodes`
    episodes each, env seeds `seed, seed + 1, ...` (the same for every agent), raw rewards. One
    row per agent (`EVALS_COLUMNS`). Reads the networks only: training goes on exactly as without.
    `env`: a vector env of the trainer's env (`make_env`, len(agents) × episodes envs) to run in
    and leave open; None: one is made and closed. Either gives the same rows (every episode
    starts from its seed).
    """
    import torch

    from .rollouts import rollout

    c, dqn = trainer.config, trainer.dqn
    agents = np.asarray(agents, dtype=np.int64)
    n = dqn.q_network.n_agents

    def policy(obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        per_agent = np.zeros((n, episodes, obs.shape[1]), np.float32)  # every agent's Q in one forward
        per_agent[agents] = obs.reshape(len(agents), episodes, -1)
        q = dqn.q_network(torch.from_numpy(per_agent))[agents]  # [len(agents), episodes, n_actions]
        return q.argmax(dim=-1).reshape(-1).numpy()

    seeds = [seed + k for _ in agents for k in range(episodes)]
    runs = rollout(c.env, policy, seeds, c.env_kwargs) if env is None else rollout(env, policy, seeds)
    rows = []
    for j, i in enumerate(agents):
        mine = runs[j * episodes:(j + 1) * episodes]
        ret = np.array([e.raw_return for e in mine])
        success = ret >= SOLVED[c.env] if c.env in SOLVED else np.array([e.success for e in mine])
        spec = trainer.specs[i]
        rows.append({"agent": spec["agent"], "seed": spec["seed"], "algo": c.algo, "msr": spec["msr"],
                     "eta": spec["eta"], "global_step": trainer.global_step, "episode": int(trainer.episode_count[i]),
                     "success_rate": float(success.mean()), "mean_return": float(ret.mean()),
                     "mean_steps": float(np.mean([e.steps for e in mine])),
                     "timeout_rate": float(np.mean([e.truncated for e in mine]))})
    return rows


def greedy_q(dqn, obs: np.ndarray) -> np.ndarray:
    """Q-values [m, n_actions] of a one-agent DQN (as `load_model` gives) at m observations."""
    import torch

    with torch.inference_mode():
        return dqn.q_network(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()


def write_eval(path: str | os.PathLike, table) -> None:
    """Write an evaluation table (DataFrame) as CSV (gzip if `path` ends in .gz), atomically."""
    write_table(path, table, EVAL_COLUMNS)


def read_eval(path: str | os.PathLike) -> pd.DataFrame:
    """Read a table written by `write_eval` into a DataFrame with `EVAL_COLUMNS`' dtypes."""
    return read_table(path, EVAL_COLUMNS, "evaluation table")


def write_evals(path: str | os.PathLike, table) -> None:
    """Write a table of evaluations during training (`EVALS_COLUMNS`) as CSV(.gz), atomically."""
    write_table(path, table, EVALS_COLUMNS)


def read_evals(path: str | os.PathLike) -> pd.DataFrame:
    """Read a table written by `write_evals`."""
    return read_table(path, EVALS_COLUMNS, "table of evaluations during training")


def eval_summary(table: pd.DataFrame, solved: float | None = None) -> pd.DataFrame:
    """One row per agent (table order): mean raw return over its evaluation episodes, their number
    and, with `solved`, the share of episodes at or above it (`solved_share`)."""
    returns = table.groupby("agent", sort=False)["raw_return"]
    out = returns.agg(mean_return="mean", episodes="size")
    if solved is not None:
        solved = checks.real(solved, "solved")
        out["solved_share"] = (table["raw_return"] >= solved).groupby(table["agent"], sort=False).mean()
    return out
