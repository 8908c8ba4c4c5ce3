"""Greedy evaluation (ε = 0) of trained agents: the raw return of fresh episodes.

Training curves mix learning with exploration (ε > 0) and change as the agent learns; the
LunarLander issue asks, like most of the literature, for each trained agent's greedy policy
on 100 new episodes. `evaluate_models` loads models saved by `train --save-model`, runs each
for `episodes` episodes with env seeds `seed, seed + 1, ...` (the same episodes for every
agent, so agents are compared on equal terms) and returns one row per episode with the
environment's raw return. `success` is the env's own `info["success"]` (maze, UAV); for
LunarLander, which has none, it is "solved": a return of at least 200.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .records import read_table, write_table

__all__ = ["EVAL_COLUMNS", "SOLVED", "evaluate_models", "greedy_q", "write_eval", "read_eval", "eval_summary"]

EVAL_COLUMNS = {"agent": str, "seed": int, "algo": str, "msr": bool, "eta": float, "eval_episode": int,
                "env_seed": int, "raw_return": float, "steps": int, "success": bool}
"""The evaluation table's columns and their types: one row per agent and evaluation episode."""
SOLVED = {"lunar": 200.0}
"""Return at or above which an episode counts as solved (Gymnasium's LunarLander threshold)."""

EVAL_SEED = 1_000_000
"""First env seed of the evaluation episodes: far from the seeds training resets with."""


def evaluate_models(paths, episodes: int = 100, seed: int = EVAL_SEED) -> dict:
    """Run each saved model's greedy policy for `episodes` episodes; returns a table (dict of columns).

    All models must come from the same env. The episodes of one model run side by side in
    `episodes` copies of the Gymnasium env (`GymBatch(stop_when_done=True)`), each stepped only
    until it ends.
    """
    from .envs import ENV_IDS, GymBatch
    from .train import load_model

    if not (isinstance(episodes, int) and not isinstance(episodes, bool) and episodes > 0):
        raise ValueError(f"episodes must be an integer > 0, got {episodes!r}")
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("paths must name at least one model file (train --save-model makes them)")
    rows = {c: [] for c in EVAL_COLUMNS}
    env_name = None
    for path in paths:
        dqn, spec, config = load_model(path)
        if env_name is not None and config.env != env_name:
            raise ValueError(f"all models must come from one env: {path} is {config.env!r}, not {env_name!r}")
        env_name = config.env
        batch = GymBatch(ENV_IDS.get(config.env, config.env), episodes, stop_when_done=True, **config.env_kwargs)
        obs = batch.reset(range(seed, seed + episodes))
        ret, steps, success = np.zeros(episodes), np.zeros(episodes, np.int64), np.zeros(episodes, bool)
        actions = np.zeros(episodes, np.int64)
        while not batch.done.all():
            active = np.flatnonzero(~batch.done)
            actions[active] = greedy_q(dqn, obs[active]).argmax(axis=1)  # the Q-values of running envs only
            obs, r, _, _, info = batch.step(actions)
            ret += r
            steps[active] += 1
            success |= info["success"]
        batch.close()
        if config.env in SOLVED:  # an env without its own success flag: solved episodes succeed
            success = ret >= SOLVED[config.env]
        for k in range(episodes):
            for c, v in (("agent", spec["agent"]), ("seed", spec["seed"]), ("algo", config.algo),
                         ("msr", spec["msr"]), ("eta", spec["eta"]), ("eval_episode", k + 1),
                         ("env_seed", seed + k), ("raw_return", ret[k]), ("steps", steps[k]),
                         ("success", success[k])):
                rows[c].append(v)
    return {c: np.asarray(v) for c, v in rows.items()}


def greedy_q(dqn, obs: np.ndarray) -> np.ndarray:
    """Q-values [m, n_actions] of a one-agent DQN (as `load_model` gives) at m observations."""
    import torch

    with torch.inference_mode():
        return dqn.q_network(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()


def write_eval(path: str | os.PathLike, table: dict) -> None:
    """Write an evaluation table as CSV (gzip if `path` ends in .gz), atomically."""
    write_table(path, table, EVAL_COLUMNS)


def read_eval(path: str | os.PathLike) -> dict:
    """Read a table written by `write_eval` into typed numpy columns."""
    return read_table(path, EVAL_COLUMNS, "evaluation table")


def eval_summary(table: dict, solved: float | None = None) -> dict[str, dict]:
    """Per agent: mean raw return over its evaluation episodes and, with `solved`, the share of
    episodes at or above it."""
    out = {}
    for agent in dict.fromkeys(table["agent"].tolist()):
        r = table["raw_return"][table["agent"] == agent]
        out[agent] = {"mean_return": float(r.mean()), "episodes": int(r.size)}
        if solved is not None:
            out[agent]["solved_share"] = float((r >= solved).mean())
    return out
