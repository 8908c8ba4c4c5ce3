"""Run episodes: the one rollout loop that evaluation, recordings, studies and notebooks share.

`rollout` steps N envs (a `make_env` vector env) with a policy and returns one `Episode` per
episode, with the env's raw rewards; `greedy_rollouts` is the greedy (ε = 0) policy of a
trained batched DQN on top of it. Nothing here logs or draws (no rerun): `scenes.py` turns
episodes into rerun scenes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import checks
from .envs import make_env, success_of
from .msr import msr_episode

__all__ = ["Episode", "rollout", "greedy_rollouts", "downscale"]

Policy = Callable[[np.ndarray, np.ndarray], Any]
"""`policy(obs [n, obs_dim] float32, active [n] bool) -> actions [n] int` or `(actions, values [n, k])`."""


@dataclass
class Episode:
    """One episode of one env, T steps: what rollouts return, recordings store and read back, and
    scenes and plots draw.

    obs [T + 1, obs_dim] float32 (the start state first, the final state last; None for an episode
    read back from a recording), actions [T] int64 (None in a recording made before actions were
    logged), raw_rewards [T] float64 (the env's), raw_return (their sum in step order, as training
    adds them up), success (the env's `info["success"]` at one of its steps; False for envs that
    report none, e.g. LunarLander), terminated / truncated (how it ended; both False for an episode
    still running when `rollout(steps=...)` stopped; success, terminated and truncated are None in
    an episode read back from a recording, which does not keep them). values [T, k]: what the
    policy returned beside its actions (e.g. Q(s_t, ·)), or None. state {name: [T + 1, ...]}: what
    `rollout`'s `observe` gave at each state (a scene adds its own: "positions" [T + 1, 2], the
    UAV's fixed "target" [2], LunarLander's "states"). frames {state index: uint8 image [H, W, 3]}:
    the rendered frames. env_index: the env it ran in; env_seed: the seed its env was reset with
    (None for a later episode of that env, which continues the env's generator).

    A recorded episode (`labelled`, or read back with `record.rollouts_from_recording`) also has
    env (the scene's short name), agent (e.g. "dqn_msr2_s0"), stage (the training episodes behind
    its policy) and the MSR series of its raw rewards: msr_rewards [T] (what MSR with η = eta
    stores, or would store for an agent without MSR) and saltation [T] bool (where it changes one).
    """

    env_index: int
    env_seed: int | None
    obs: np.ndarray | None
    actions: np.ndarray | None
    raw_rewards: np.ndarray
    success: bool | None
    terminated: bool | None
    truncated: bool | None
    values: np.ndarray | None = None
    state: dict = field(default_factory=dict)
    frames: dict = field(default_factory=dict)
    env: str = ""
    agent: str = ""
    stage: int = 0
    eta: float | None = None
    msr_rewards: np.ndarray | None = None
    saltation: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return len(self.raw_rewards)

    @property
    def raw_return(self) -> float:
        return float(np.cumsum(np.r_[0.0, self.raw_rewards])[-1])  # 0 + r_0 + r_1 + ..., in step order

    @property
    def positions(self) -> np.ndarray:
        """state["positions"] [T + 1, 2]: maze cells (row, col), UAV world (x, y), LunarLander (x, y)."""
        return self.state["positions"]

    def labelled(self, env: str, agent: str, stage: int, eta: float, state: dict | None = None) -> Episode:
        """This episode as recorded: of `env`'s scene, agent `agent` at training stage `stage`, with
        the MSR series of η = `eta` (`msr.msr_episode`); `state` (default its own) as the scene keeps it."""
        msr_rewards, saltation = msr_episode(self.raw_rewards, eta, return_mask=True)
        return replace(self, env=env, agent=agent, stage=stage, eta=eta, msr_rewards=msr_rewards,
                       saltation=saltation, state=self.state if state is None else state)


def downscale(img: np.ndarray, factor: int) -> np.ndarray:
    """An image [H, W, C] shrunk by an integer `factor` (block mean, rounded), uint8."""
    if factor == 1:
        return img
    h, w = img.shape[0] // factor, img.shape[1] // factor
    return img[: h * factor, : w * factor].reshape(h, factor, w, factor, -1).mean((1, 3)).round().astype(np.uint8)


def _renderer(vec, frame_every: int, factor: int):
    """A function i → env i's current frame (downscaled), or None when frames are not asked for."""
    if not frame_every:
        return None
    envs = getattr(vec, "envs", None)
    if envs is None or vec.render_mode != "rgb_array":
        raise ValueError("frame_every needs envs made with render_mode='rgb_array' (a Gymnasium env, "
                         "e.g. LunarLander); the batched maze and UAV envs do not render")
    return lambda i: downscale(envs[i].render(), factor)


def rollout(env, policy: Policy, seeds: Sequence[int | None], env_kwargs: dict | None = None, *,
            steps: int | None = None, observe: Callable | None = None, frame_every: int = 0,
            frame_downscale: int = 1, **make_kwargs) -> list[Episode]:
    """Run `len(seeds)` envs side by side with `policy`; returns their episodes (list of `Episode`).

    Example, a uniform random policy for one UAV episode per seed:

        rng = np.random.default_rng(0)
        episodes = rollout("uav", lambda obs, active: rng.integers(0, 3, len(obs)), seeds=[1, 2, 3])
        [(e.steps, e.raw_return, e.success) for e in episodes]

    Args:
        env: a short name or Gymnasium id (made with `make_env(env, len(seeds), env_kwargs,
            **make_kwargs)` and closed at the end; `make_kwargs` e.g. `render_mode="rgb_array"`),
            or a `VectorEnv` from `make_env` with `num_envs == len(seeds)` (used as it is and left
            open; then no `env_kwargs` or `make_kwargs`).
        policy: `policy(obs, active) -> actions` or `-> (actions, values)`: obs [n, obs_dim]
            float32, active [n] bool (the envs whose episode is running; the others' actions
            are ignored), actions [n] int, values [n, k] (kept per step in `Episode.values`).
        seeds: env i is reset with `seeds[i]` (None: its own generator, unseeded).
        steps: None (default): one episode per env, each env stepped until its episode ends;
            returns n episodes, episode i from env i. An int: exactly `steps` steps of all envs,
            each finished env restarted at once (its generator continues); returns every
            episode begun, ordered by env, then time (the last of each env may be unfinished).
        observe: `observe(vec_env, obs) -> {name: [n, ...]}`, called at every state (after
            reset and after each step, before any restart); kept per episode in `Episode.state`.
        frame_every: > 0 keeps env i's rendered frame at every `frame_every`-th state of an
            episode and at its first and last (envs made with `render_mode="rgb_array"`),
            shrunk by `frame_downscale`.

    With `steps=None` a finished env is restarted too (Gymnasium's sync vector env in
    `AutoresetMode.DISABLED` refuses to step a finished sub-env) and what it does after its
    episode is ignored; all envs are stepped until the longest episode ends. The raw rewards and
    observations are exactly those of N separate Gymnasium envs reset with the same seeds and
    given the same actions.
    """
    seeds = [None if s is None else checks.seed(s, "seeds") for s in seeds]
    if not seeds:
        raise ValueError("seeds must name at least one env seed (or None)")
    if steps is not None:
        steps = checks.count(steps, "steps")
    frame_every = checks.count(frame_every, "frame_every", 0)
    frame_downscale = checks.count(frame_downscale, "frame_downscale")
    own = isinstance(env, str)
    if not own and (env_kwargs or make_kwargs):
        raise ValueError("env_kwargs and make_kwargs go to make_env: pass an env name, or make the env with them")
    vec = make_env(env, len(seeds), env_kwargs, **make_kwargs) if own else env
    try:
        if vec.num_envs != len(seeds):
            raise ValueError(f"seeds must have one entry per env ({vec.num_envs}), got {len(seeds)}")
        return _run(vec, policy, seeds, steps, observe, _renderer(vec, frame_every, frame_downscale), frame_every)
    finally:
        if own:
            vec.close()


def _run(vec, policy, seeds, steps, observe, render, frame_every) -> list[Episode]:
    n = vec.num_envs
    obs, _ = vec.reset(seed=seeds)
    # per-step records of all envs, sliced into episodes at the end
    step_obs, actions, rewards, values, success, states = [], [], [], [], [], []
    # the running episode of each env: first step index, start obs and state, seed, frames, length
    first, length = np.zeros(n, np.int64), np.zeros(n, np.int64)
    start_obs, env_seed = list(obs.copy()), list(seeds)
    start_state = _per_env(_rows(observe(vec, obs)) if observe else {}, range(n))
    frames = [{0: render(i)} if render else {} for i in range(n)]
    spans: list[tuple] = []  # (env, first step, stop step, terminated, truncated, start obs, start state, seed, frames)
    done = np.zeros(n, bool)  # steps=None: the envs whose one episode has ended
    t = 0
    while (not done.all()) if steps is None else t < steps:
        active = ~done
        out = policy(obs, active.copy())
        a, v = out if isinstance(out, tuple) else (out, None)
        a = np.array(a)  # a copy: a policy may reuse its array
        obs, r, term, trunc, info = vec.step(a)
        step_obs.append(obs)
        actions.append(a)
        rewards.append(r)
        success.append(success_of(info, n))
        if v is not None:
            values.append(np.asarray(v))
        if observe:
            states.append(_rows(observe(vec, obs)))
        end = term | trunc
        length[active] += 1
        if render:
            for i in np.flatnonzero(active):
                if end[i] or length[i] % frame_every == 0:
                    frames[i][int(length[i])] = render(i)
        t += 1
        for i in np.flatnonzero(end & active):
            spans.append((i, first[i], t, bool(term[i]), bool(trunc[i]), start_obs[i], start_state[i], env_seed[i],
                          frames[i]))
            length[i] = 0  # no episode running in env i until it restarts
        if steps is None:
            done |= end
        more = (not done.all()) if steps is None else t < steps
        if end.any() and more:
            obs, _ = vec.reset(options={"reset_mask": end})
            if steps is not None:  # the restarted envs begin new episodes
                restarted = np.flatnonzero(end)
                fresh = _per_env(_rows(observe(vec, obs)) if observe else {}, restarted)
                for i, state in zip(restarted, fresh):
                    first[i], env_seed[i] = t, None
                    start_obs[i], start_state[i] = obs[i].copy(), state
                    frames[i] = {0: render(i)} if render else {}
    if steps is not None:  # the episodes still running
        for i in range(n):
            if length[i]:
                spans.append((i, first[i], t, False, False, start_obs[i], start_state[i], env_seed[i], frames[i]))
    all_obs, all_act, all_rew = np.stack(step_obs), np.stack(actions), np.stack(rewards)
    all_success = np.stack(success)
    all_values = np.stack(values) if values else None
    all_state = {k: np.stack([s[k] for s in states]) for k in states[0]} if states else {}
    out = []
    for i, t0, t1, terminated, truncated, o0, s0, seed, fr in sorted(spans, key=lambda s: (s[0], s[1])):
        out.append(Episode(
            env_index=int(i), env_seed=seed, obs=np.concatenate([o0[None], all_obs[t0:t1, i]]),
            actions=all_act[t0:t1, i].astype(np.int64), raw_rewards=all_rew[t0:t1, i].astype(np.float64),
            success=bool(all_success[t0:t1, i].any()), terminated=terminated, truncated=truncated,
            values=None if all_values is None else all_values[t0:t1, i],
            state={k: np.concatenate([np.asarray(s0[k])[None], x[t0:t1, i]]) for k, x in all_state.items()},
            frames=fr))
    return out


def _rows(state: dict) -> dict:
    """`observe`'s output with every value an array (copied: envs may hand out views)."""
    return {k: np.array(v) for k, v in state.items()}


def _per_env(state: dict, envs) -> list[dict]:
    """{name: [n, ...]} → one {name: [...]} per env index in `envs`."""
    return [{k: v[i] for k, v in state.items()} for i in envs]


def greedy_rollouts(dqn, agents: Sequence[int], env: str = "maze", env_kwargs: dict | None = None,
                    seed: int = 0, **rollout_kwargs) -> list[Episode]:
    """One greedy episode (ε = 0) for each agent index in `agents` of a batched `dqn`, all in one batch.

    Env k is agent `agents[k]`'s and every env is reset with `seed`, so all of them (an MSR agent
    and its baseline) face the same episode. The Q-values of all the agents' current states are
    computed together each step (`dqn.q_values`, [n_agents, n_actions]) and kept in
    `Episode.values` [T, n_actions]. `rollout_kwargs` go to `rollout` (`observe`, `frame_every`,
    `frame_downscale`, `render_mode`, ...).
    """
    idx = np.asarray(agents, dtype=np.int64)
    n_agents = dqn.q_network.n_agents

    def policy(obs: np.ndarray, active: np.ndarray):
        full = np.zeros((n_agents, obs.shape[1]), np.float32)
        full[idx] = obs
        q = dqn.q_values(full)[idx]
        return q.argmax(axis=1), q

    return rollout(env, policy, [seed] * len(idx), env_kwargs, **rollout_kwargs)
