"""rerun recordings (rerun-sdk 0.41) of training runs and greedy rollouts, for the maze, the UAV
task and LunarLander.

A recording holds two kinds of data, each under its own entity paths:

- training scalars per agent, on the timelines `episode` and `global_step`, read straight from
  the record table: `agents/<agent>/charts/episodic_return` (raw reward),
  `.../charts/hit_rate`, `.../charts/epsilon`, `.../losses/td_loss`, `.../msr/modified_share`;
- greedy rollouts (ε = 0), on the timeline `frame` (unique across all rollouts of a file) plus
  `episode` (the training stage) and `rollout_step`. Every env logs
  `rollouts/<agent>/reward/raw` and `.../reward/msr` (what MSR would store; the raw reward is
  the environment's), `.../reward/saltation` (markers where MSR changes the reward),
  `rollouts/<agent>/q_values` (a bar chart of Q(s, ·) per step) and `rollouts/<agent>/action`
  (the greedy action taken there). The env's *scene* adds its own part:
  - maze: `rollouts/<agent>/scene/{cells,grid,goal}` (static), `.../scene/{agent,path}`;
  - UAV: `rollouts/<agent>/scene/{arena,obstacles}` (static), `.../scene/{target,uav,heading,
    path,beams}`, drawn y-up like the env's own render (rerun's 2-D view has y down, so a world
    point (x, y) is logged at (x, size − y));
  - LunarLander: `rollouts/<agent>/scene/frame` (the env's rendered frame, downscaled, JPEG,
    every `frame_every`-th state plus the first and last) and `rollouts/<agent>/state/{x, y, vx,
    vy, angle, angular_velocity, left_leg, right_leg}` (the 8-dim observation per step).

Styling is logged once as static data, and `make_blueprint` lays out scene and series side by
side; `Recorder` is a training callback (`train(..., callbacks=[recorder])`). Files are written
under a temporary name and renamed when complete. `rollouts_from_recording` reads rollouts back
(for static pictures and checks).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .envs import ENV_IDS, GymBatch
from .msr import msr_reward

__all__ = ["Rollout", "Scene", "Recorder", "SCENE_ENVS", "scene_for", "greedy_rollouts", "log_training",
           "log_static", "log_rollout", "make_blueprint", "record_model", "check_recording_path", "check_scene_env",
           "read_recording", "rollouts_from_recording", "show"]

RAW, MSR_COLOR, MARK = [31, 119, 180], [255, 127, 14], [214, 39, 40]
SCALARS = {  # entity under agents/<agent>/ → record table column (or derived)
    "charts/episodic_return": "raw_return",
    "charts/hit_rate": "hit_rate",
    "charts/epsilon": "epsilon",
    "losses/td_loss": "td_loss",
    "msr/modified_share": "modified_share",
}
FRAME_DOWNSCALE = 2
"""Rendered frames are shrunk by this factor (block mean): LunarLander's 600×400 → 300×200."""
FRAME_JPEG_QUALITY = 75
"""JPEG quality of logged frames (about 3.5 KB a LunarLander frame at 300×200)."""


def _rr():
    os.environ.setdefault("RERUN_NOTEBOOK_ASSET", "serve-local")
    import rerun as rr
    return rr


@dataclass
class Rollout:
    """One greedy episode of one agent: what a scene and its series are drawn from.

    positions [T + 1, 2] (start included: maze cells (row, col), UAV world (x, y), LunarLander the
    observation's (x, y)), actions [T], raw_rewards [T] (the env's), q_values [T, n_actions] (at
    each step's state), eta (for the MSR series), episode (the training stage it was taken at),
    success (the env's `info["success"]`; LunarLander reports none: False). `scene` holds what
    else the env's scene draws: UAV `headings` [T + 1], `beams` [T + 1, n_beams] (radar readings),
    `target` [2]; LunarLander `states` [T + 1, 8] (observations), `frames` {state index: uint8
    image [H, W, 3]} (downscaled, every `frame_every`-th state plus the first and last).
    """

    agent: str
    episode: int
    positions: np.ndarray
    actions: np.ndarray
    raw_rewards: np.ndarray
    q_values: np.ndarray
    eta: float
    success: bool
    scene: dict = field(default_factory=dict)
    msr_rewards: np.ndarray = field(init=False)
    saltation: np.ndarray = field(init=False)

    def __post_init__(self):
        prev = np.r_[np.nan, self.raw_rewards[:-1]]  # the first step has no previous reward
        self.msr_rewards, self.saltation = msr_reward(self.raw_rewards, prev, self.eta, return_mask=True)

    @property
    def steps(self) -> int:
        return len(self.actions)


def _by_stage(stages: np.ndarray, vals: list) -> dict[int, list]:
    """{stage: [its values, in order]} from per-row stages [k] and values."""
    out: dict[int, list] = {}
    for stage, v in zip(stages.tolist(), vals):
        out.setdefault(stage, []).append(v)
    return out


def _series(batches, component: str):
    """(episode [k], rollout_step [k], values) of one entity's temporal rows, in `frame` order."""
    frames, episodes, steps, vals = [], [], [], []
    for b in batches or []:
        if component in b.schema.names and "frame" in b.schema.names:
            frames += b.column("frame").to_pylist()
            episodes += b.column("episode").to_pylist()
            steps += b.column("rollout_step").to_pylist()
            vals += [v[0] if isinstance(v, list) and len(v) == 1 else v for v in b.column(component).to_pylist()]
    order = np.argsort(frames, kind="stable")
    return (np.array(episodes, dtype=np.int64)[order], np.array(steps, dtype=np.int64)[order],
            [vals[i] for i in order])


def _static(batches, component: str):
    """The values of one static component (the first row that has it)."""
    for b in batches or []:
        if component in b.schema.names:
            return b.column(component).to_pylist()[0]
    raise ValueError(f"no static {component}")


def _check_frame_every(frame_every) -> int:
    if not isinstance(frame_every, int) or isinstance(frame_every, bool) or frame_every < 1:
        raise ValueError(f"frame_every must be an integer >= 1 (states between logged frames), got {frame_every!r}")
    return frame_every


class Scene:
    """The per-env part of rollout recordings (the rest, rewards and Q bars, is shared).

    A scene makes the env rollouts run in (`make_batch(n)`, with the batched-env interface),
    says what each state adds to a `Rollout` (`state`: arrays [n, ...], "positions" [n, 2]
    always; `extras`: per-episode data), logs its fixed and per-frame entities under
    `rollouts/<agent>/`, gives its blueprint views and reads them back. `scene_for(env)` picks
    the one for an env.
    """

    names: tuple[str, ...] = ()
    """Short env name (first) and Gymnasium id this scene draws."""
    marker = ""
    """An entity (under rollouts/<agent>/) only this scene logs: tells recordings apart."""

    def __init__(self, env_kwargs: dict | None = None, frame_every: int = 4):
        self.env_kwargs, self.frame_every = dict(env_kwargs or {}), _check_frame_every(frame_every)

    def make_batch(self, n: int):
        raise NotImplementedError

    def state(self, batch, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {"positions": batch.positions}

    def extras(self, batch, k: int) -> dict:
        return {}

    def log_static(self, rec, agent: str) -> None:
        """The scene's fixed parts, once per agent."""

    def log_state(self, rec, base: str, rollout: Rollout, t: int) -> None:
        """The scene at state t of `rollout` (the frame's time is already set)."""
        raise NotImplementedError

    def views(self, base: str):
        """(the scene's 2-D view, [more series views]) for the rollouts tab."""
        import rerun.blueprint as rrb
        return rrb.Spatial2DView(origin=f"{base}/scene", name=f"rollout: {base.split('/')[-1]}"), []

    @classmethod
    def read(cls, entities: dict, base: str, frames: bool = False) -> dict[int, dict]:
        """{stage: what the scene adds to a rollout read back (positions and more)}."""
        raise NotImplementedError


class MazeScene(Scene):
    """The grid maze: cells as an image (one pixel per cell, so cell (r, c) covers [c, c+1] ×
    [r, r+1]: white free, black obstacles), grid lines, the goal (green); per frame the agent's
    box and its path so far."""

    names = ("maze", ENV_IDS["maze"])
    marker = "scene/agent"

    def __init__(self, env_kwargs: dict | None = None, frame_every: int = 4):
        from .envs.maze import make_maze

        super().__init__(env_kwargs, frame_every)
        self.maze = make_maze(**self.env_kwargs)

    def make_batch(self, n: int):
        from .envs.maze import BatchedGridMaze
        return BatchedGridMaze(n, **self.env_kwargs)

    def log_static(self, rec, agent: str) -> None:
        rr, maze = _rr(), self.maze
        h, w = maze.shape
        base = f"rollouts/{agent}/scene"
        cells = np.where(maze.obstacle[..., None], 0, 255).astype(np.uint8).repeat(3, axis=-1)
        rec.log(f"{base}/cells", rr.Image(cells, draw_order=-10.0), static=True)
        lines = [[[0, r], [w, r]] for r in range(h + 1)] + [[[c, 0], [c, h]] for c in range(w + 1)]
        rec.log(f"{base}/grid", rr.LineStrips2D(lines, colors=[200, 200, 200], radii=0.02), static=True)
        rec.log(f"{base}/goal", rr.Points2D([[maze.goal[1] + 0.5, maze.goal[0] + 0.5]], radii=0.4,
                                            colors=[0, 170, 0], labels="goal"), static=True)

    def log_state(self, rec, base: str, rollout: Rollout, t: int) -> None:
        rr = _rr()
        centers = rollout.positions[: t + 1, ::-1] + 0.5  # (row, col) → (x, y) cell centres
        rec.log(f"{base}/scene/agent", rr.Boxes2D(centers=centers[t:], half_sizes=[[0.28, 0.28]], radii=0.1,
                                                  colors=[220, 0, 0]))
        rec.log(f"{base}/scene/path", rr.LineStrips2D([centers], colors=[220, 0, 0], radii=0.05))

    @classmethod
    def read(cls, entities: dict, base: str, frames: bool = False) -> dict[int, dict]:
        stages, _, boxes = _series(entities[f"{base}/scene/agent"], "Boxes2D:centers")
        return {s: {"positions": (np.array(b) - 0.5)[:, ::-1].round().astype(int)}
                for s, b in _by_stage(stages, boxes).items()}


class UAVScene(Scene):
    """The UAV arena (Fig. 11 look, y up): the boundary and the obstacle circles (filled discs of
    their radius, static); per frame the target (a disc of the capture radius), the UAV, a heading
    arrow, the trajectory so far and the radar beams, each a segment to where it reads
    (length = reading × radar_range)."""

    names = ("uav", ENV_IDS["uav"])
    marker = "scene/uav"

    def __init__(self, env_kwargs: dict | None = None, frame_every: int = 4):
        from .envs.uav import UAVSpec

        super().__init__(env_kwargs, frame_every)
        self.uav = UAVSpec(**self.env_kwargs)

    def screen(self, xy) -> np.ndarray:
        """World (x, y) [..., 2] → logged (x, size − y): rerun's 2-D view has y down."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack([xy[..., 0], self.uav.size - xy[..., 1]], -1)

    def make_batch(self, n: int):
        from .envs.uav import BatchedUAVSearch
        return BatchedUAVSearch(n, **self.env_kwargs)

    def state(self, batch, obs: np.ndarray) -> dict[str, np.ndarray]:
        from .envs.uav import radar

        pos, heading = batch.positions, batch.headings
        return {"positions": pos, "headings": heading, "beams": radar(self.uav, pos, heading)}

    def extras(self, batch, k: int) -> dict:
        return {"target": batch.targets[k]}

    def log_static(self, rec, agent: str) -> None:
        rr, s, circles = _rr(), self.uav.size, self.uav.obstacles
        base = f"rollouts/{agent}/scene"
        rec.log(f"{base}/arena", rr.LineStrips2D([[[0, 0], [s, 0], [s, s], [0, s], [0, 0]]], colors=[0, 0, 0],
                                                 radii=0.03, draw_order=0.0), static=True)
        rec.log(f"{base}/obstacles", rr.Points2D(self.screen(circles[:, :2]), radii=circles[:, 2],
                                                 colors=[110, 110, 110], draw_order=1.0), static=True)

    def log_state(self, rec, base: str, rollout: Rollout, t: int) -> None:
        rr, uav, sc = _rr(), self.uav, rollout.scene
        if t == 0:
            rec.log(f"{base}/scene/target", rr.Points2D(self.screen(sc["target"][None]), radii=uav.capture_radius,
                                                        colors=[0, 170, 0], labels="target", draw_order=2.0))
        pos, heading = self.screen(rollout.positions[t]), sc["headings"][t]
        angles = heading + uav.beam_offsets
        ends = pos + (sc["beams"][t] * uav.radar_range)[:, None] * np.stack([np.cos(angles), -np.sin(angles)], -1)
        rec.log(f"{base}/scene/beams", rr.LineStrips2D([[pos, e] for e in ends], colors=[255, 170, 60], radii=0.02,
                                                       draw_order=3.0))
        rec.log(f"{base}/scene/path", rr.LineStrips2D([self.screen(rollout.positions[: t + 1])], colors=[40, 90, 220],
                                                      radii=0.04, draw_order=4.0))
        rec.log(f"{base}/scene/heading", rr.Arrows2D(origins=[pos], vectors=[[0.45 * np.cos(heading),
                                                                             -0.45 * np.sin(heading)]],
                                                     colors=[120, 0, 0], radii=0.04, draw_order=5.0))
        rec.log(f"{base}/scene/uav", rr.Points2D([pos], radii=0.18, colors=[220, 0, 0], draw_order=6.0))

    def views(self, base: str):
        import rerun.blueprint as rrb

        lo, hi = -0.3, self.uav.size + 0.3
        return rrb.Spatial2DView(origin=f"{base}/scene", name=f"rollout: {base.split('/')[-1]}",
                                 background=[255, 255, 255],
                                 visual_bounds=rrb.VisualBounds2D(x_range=[lo, hi], y_range=[lo, hi])), []

    @classmethod
    def read(cls, entities: dict, base: str, frames: bool = False) -> dict[int, dict]:
        size = max(p[1] for p in _static(entities[f"{base}/scene/arena"], "LineStrips2D:strips")[0])

        def unflip(points) -> np.ndarray:
            points = np.array(points, dtype=np.float64)
            return np.c_[points[:, 0], size - points[:, 1]]

        stages, _, pts = _series(entities[f"{base}/scene/uav"], "Points2D:positions")
        t_stages, _, targets = _series(entities[f"{base}/scene/target"], "Points2D:positions")
        a_stages, _, arrows = _series(entities[f"{base}/scene/heading"], "Arrows2D:vectors")
        target = dict(zip(t_stages.tolist(), targets))
        heads = _by_stage(a_stages, arrows)
        return {s: {"positions": unflip(p), "target": unflip([target[s]])[0],
                    "headings": np.arctan2([-v[1] for v in heads[s]], [v[0] for v in heads[s]])}
                for s, p in _by_stage(stages, pts).items()}


class _RenderedEnvs(GymBatch):
    """One Gymnasium env per rollout, made with render_mode="rgb_array", each stepped only until
    it is done (`GymBatch(stop_when_done=True)`). `frames[i]` keeps env i's rendered frame at
    every `frame_every`-th state and at its first and last, shrunk by `FRAME_DOWNSCALE`."""

    def __init__(self, env_id: str, n: int, env_kwargs: dict, frame_every: int):
        super().__init__(env_id, n, stop_when_done=True, render_mode="rgb_array", **env_kwargs)
        self.frame_every = frame_every
        self.frames: list[dict[int, np.ndarray]] = [{} for _ in range(n)]
        self.t = np.zeros(n, np.int64)

    def _frame(self, i: int) -> np.ndarray:
        img, f = self.envs[i].render(), FRAME_DOWNSCALE
        h, w = img.shape[0] // f, img.shape[1] // f
        return img[: h * f, : w * f].reshape(h, f, w, f, -1).mean((1, 3)).round().astype(np.uint8)

    def reset(self, seeds) -> np.ndarray:
        obs = super().reset(seeds)
        self.frames = [{0: self._frame(i)} for i in range(self.n_envs)]
        self.t[:] = 0
        return obs

    def step(self, actions):
        active = np.flatnonzero(~self.done)
        out = super().step(actions)
        for i in active:
            self.t[i] += 1
            if self.done[i] or self.t[i] % self.frame_every == 0:
                self.frames[i][int(self.t[i])] = self._frame(i)
        return out


class LunarScene(Scene):
    """LunarLander: the env's own rendered frames (downscaled, JPEG, every `frame_every`-th
    state plus the first and last, so a 1000-step rollout is about 1 MB) and the lander's state
    per step as scalars. Its saltations: leg contact +10, crash −100, coming to rest +100."""

    names = ("lunar", ENV_IDS["lunar"])
    marker = "state/x"
    STATE = ("x", "y", "vx", "vy", "angle", "angular_velocity", "left_leg", "right_leg")
    """The 8-dim observation, in order (legs: 1 while in ground contact)."""

    def make_batch(self, n: int):
        return _RenderedEnvs(ENV_IDS["lunar"], n, self.env_kwargs, self.frame_every)

    def state(self, batch, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {"positions": obs[:, :2].astype(np.float64), "states": obs.copy()}

    def extras(self, batch, k: int) -> dict:
        return {"frames": batch.frames[k]}

    def log_static(self, rec, agent: str) -> None:
        rr = _rr()
        for name in self.STATE:
            rec.log(f"rollouts/{agent}/state/{name}", rr.SeriesLines(names=name), static=True)

    def log_state(self, rec, base: str, rollout: Rollout, t: int) -> None:
        rr = _rr()
        frame = rollout.scene["frames"].get(t)
        if frame is not None:
            rec.log(f"{base}/scene/frame", rr.Image(frame).compress(jpeg_quality=FRAME_JPEG_QUALITY))
        for name, value in zip(self.STATE, rollout.scene["states"][t].tolist()):
            rec.log(f"{base}/state/{name}", rr.Scalars(value))

    def views(self, base: str):
        import rerun.blueprint as rrb

        scene, _ = super().views(base)
        return scene, [rrb.TimeSeriesView(origin=f"{base}/state", name="lander state")]

    @classmethod
    def read(cls, entities: dict, base: str, frames: bool = False) -> dict[int, dict]:
        columns = [_series(entities[f"{base}/state/{name}"], "Scalars:scalars") for name in cls.STATE]
        stages = columns[0][0]
        f_stages, f_steps, blobs = _series(entities.get(f"{base}/scene/frame"), "EncodedImage:blob")
        out = {}
        for s in dict.fromkeys(stages.tolist()):
            states = np.array([np.array(vals)[st == s] for st, _, vals in columns]).T  # [T + 1, 8]
            out[s] = {"positions": states[:, :2], "states": states, "frame_steps": f_steps[f_stages == s]}
            if frames:
                from PIL import Image

                out[s]["frames"] = np.stack([np.asarray(Image.open(io.BytesIO(bytes(b))).convert("RGB"))
                                             for b, st in zip(blobs, f_stages) if st == s])
        return out


_SCENES = (MazeScene, UAVScene, LunarScene)
SCENE_ENVS = tuple(name for cls in _SCENES for name in cls.names)
"""Envs with a rollout scene: short names and their Gymnasium ids."""


def check_scene_env(env: str) -> None:
    if env not in SCENE_ENVS:
        raise ValueError(f"env must be one of {SCENE_ENVS} to record rollouts (no other env has a scene), "
                         f"got {env!r}")


def scene_for(env: str = "maze", env_kwargs: dict | None = None, frame_every: int = 4) -> Scene:
    """The scene of `env` (a short name or Gymnasium id from `SCENE_ENVS`), for `env_kwargs`.
    `frame_every`: states between logged frames (LunarLander)."""
    check_scene_env(env)
    return next(cls for cls in _SCENES if env in cls.names)(env_kwargs, frame_every)


def greedy_rollouts(dqn, agents: list[int], names: list[str], etas: list[float], env: str = "maze",
                    env_kwargs: dict | None = None, seed: int = 0, episode: int = 0,
                    frame_every: int = 4) -> list[Rollout]:
    """Run one greedy episode (ε = 0) for each agent index in `agents`, all in one batch.

    Every agent's env is reset with `seed`, so all of them (an MSR agent and its baseline) face
    the same episode (in the UAV task and LunarLander the start varies with the seed). The env's
    scene (`scene_for`) makes the envs and says what each state adds to the `Rollout`.
    """
    scene = scene_for(env, env_kwargs, frame_every)
    n = len(agents)
    batch = scene.make_batch(n)
    try:
        obs = batch.reset([seed] * n)
        states, actions, rewards, qs = [scene.state(batch, obs)], [], [], []
        done = np.zeros(n, bool)
        ended_at = np.full(n, -1)
        success = np.zeros(n, bool)
        idx = np.asarray(agents)
        while not done.all():
            q = _agent_q(dqn, idx, obs)
            a = q.argmax(axis=1)
            obs, r, term, trunc, info = batch.step(a)
            for lst, v in ((states, scene.state(batch, obs)), (actions, a), (rewards, r), (qs, q)):
                lst.append(v)
            new = (term | trunc) & ~done
            ended_at[new] = len(actions)
            success[new] = info["success"][new]
            done |= new
        extras = [scene.extras(batch, k) for k in range(n)]
    finally:
        if hasattr(batch, "close"):
            batch.close()
    S = {key: np.stack([s[key] for s in states]) for key in states[0]}
    A, R, Q = np.stack(actions), np.stack(rewards), np.stack(qs)
    out = []
    for k in range(n):
        T = ended_at[k]
        more = {key: v[: T + 1, k] for key, v in S.items() if key != "positions"}
        out.append(Rollout(names[k], episode, S["positions"][: T + 1, k], A[:T, k], R[:T, k], Q[:T, k], etas[k],
                           bool(success[k]), {**more, **extras[k]}))
    return out


def _agent_q(dqn, idx: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Q-values [len(idx), n_actions] of the agents `idx` of a batched DQN at their own obs."""
    full = np.zeros((dqn.q_network.n_agents, obs.shape[1]), np.float32)
    full[idx] = obs
    return dqn.q_values(full)[idx]


def log_static(rec, scene: Scene, agent: str, msr: bool = True, eta: float = 2.0) -> None:
    """An agent's fixed parts, once: the scene's, and the series styles. For an agent without MSR
    (`msr=False`) the MSR series is labelled as what MSR with `eta` would store: its replay stores
    the raw reward."""
    rr = _rr()
    scene.log_static(rec, agent)
    msr_label = f"MSR reward (stored, η={eta:g})" if msr else f"what MSR (η={eta:g}) would store"
    for name, color, label in (("raw", RAW, "raw reward (env)"), ("msr", MSR_COLOR, msr_label)):
        rec.log(f"rollouts/{agent}/reward/{name}", rr.SeriesLines(colors=color, names=label), static=True)
    rec.log(f"rollouts/{agent}/reward/saltation", rr.SeriesPoints(colors=MARK, names="saltation (MSR changes it)",
                                                                  markers="circle", marker_sizes=6), static=True)


def log_rollout(rec, rollout: Rollout, first_frame: int, scene: Scene) -> int:
    """Log one rollout from `first_frame` on, its scene drawn by `scene` (`scene_for(env)`);
    returns the next frame.

    Frame t shows the state s_t (the scene) and its Q(s_t, ·) and greedy action; for t ≥ 1 also
    the reward of the step that led to it (raw, MSR, a saltation mark). The last frame is the
    end state: its Q bars are cleared.
    """
    rr = _rr()
    base = f"rollouts/{rollout.agent}"
    for t in range(rollout.steps + 1):
        rec.set_time("frame", sequence=first_frame + t)
        rec.set_time("rollout_step", sequence=t)
        rec.set_time("episode", sequence=rollout.episode)
        scene.log_state(rec, base, rollout, t)
        if t < rollout.steps:
            rec.log(f"{base}/q_values", rr.BarChart(rollout.q_values[t]))
            rec.log(f"{base}/action", rr.Scalars(float(rollout.actions[t])))
        else:
            rec.log(f"{base}/q_values", rr.Clear(recursive=False))
        if t == 0:
            continue
        s = t - 1  # the step that led here
        rec.log(f"{base}/reward/raw", rr.Scalars(rollout.raw_rewards[s]))
        rec.log(f"{base}/reward/msr", rr.Scalars(rollout.msr_rewards[s]))
        if rollout.saltation[s]:
            rec.log(f"{base}/reward/saltation", rr.Scalars(rollout.msr_rewards[s]))
    return first_frame + rollout.steps + 1


def log_training(rec, table: dict) -> None:
    """The record table's per-episode scalars, per agent, in bulk (`send_columns`)."""
    rr = _rr()
    for agent in dict.fromkeys(table["agent"]):
        m = table["agent"] == agent
        cols = {c: table[c][m] for c in ("raw_return", "hit_rate", "epsilon", "td_loss")}
        cols["modified_share"] = table["msr_modified"][m] / table["steps"][m]
        idx = [rr.TimeColumn("episode", sequence=table["episode"][m]),
               rr.TimeColumn("global_step", sequence=table["global_step"][m])]
        for entity, col in SCALARS.items():
            rec.send_columns(f"agents/{agent}/{entity}", indexes=idx, columns=rr.Scalars.columns(scalars=cols[col]))


def make_blueprint(agent: str, agents: list[str] | None = None, env: str = "maze", env_kwargs: dict | None = None):
    """Default layout. Tab "rollouts": `agent`'s rollout scene (the env's: maze or UAV arena, or
    LunarLander's frames) beside its raw vs MSR reward series, (LunarLander) the lander's state,
    and Q-values, on the `frame` timeline (opened first). Tab "training", when `agents` are given:
    their episodic return and hit rate, which live on the `episode` timeline."""
    import rerun.blueprint as rrb

    base = f"rollouts/{agent}"
    scene_view, series = scene_for(env, env_kwargs).views(base)
    rollouts = rrb.Horizontal(
        scene_view,
        rrb.Vertical(rrb.TimeSeriesView(origin=f"{base}/reward", name="reward: raw vs MSR"), *series,
                     rrb.BarChartView(origin=f"{base}/q_values", name="Q(s, ·)")),
        name="rollouts (timeline: frame)",
    )
    tabs = [rollouts]
    if agents:
        tabs.append(rrb.Vertical(
            *[rrb.TimeSeriesView(origin="agents", contents=[f"/agents/{a}/charts/{chart}" for a in agents],
                                 name=title)
              for chart, title in (("episodic_return", "episodic return (raw)"), ("hit_rate", "hit rate"))],
            name="training (timeline: episode)",
        ))
    return rrb.Blueprint(rrb.Tabs(*tabs), rrb.TimePanel(timeline="frame", state="expanded"),
                         rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"))


def check_recording_path(path: str | os.PathLike) -> Path:
    """A writable `.rrd` path, or a ValueError that says what is wrong with it."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"a recording path must end in .rrd, got {str(path)!r}")
    if not path.parent.is_dir() or not os.access(path.parent, os.W_OK):
        raise ValueError(f"cannot write the recording {str(path)!r}: its folder is missing or not writable")
    return path


class _RecordingFile:
    """A recording stream written to `path` through a temporary file, renamed on `close()`,
    so an interrupted run never leaves a half-written .rrd under the final name."""

    def __init__(self, path: str | os.PathLike, blueprint):
        self.path = check_recording_path(path)
        self.tmp = self.path.with_name(f".{self.path.name}.partial")
        self.rec = _rr().RecordingStream("msr_tutorial")
        self.rec.save(self.tmp, default_blueprint=blueprint)

    def close(self) -> Path:
        self.rec.disconnect()
        os.replace(self.tmp, self.path)
        return self.path


class Recorder:
    """Training callback: a greedy rollout of the recorded agents every `every` episodes.

    Rollouts are taken for `agents` (indices into the batch; default the first seed of each
    MSR setting) whenever the slowest agent passes a multiple of `every` episodes, and once
    at the end; the rollout at stage k resets its env with seed k, so every recorded agent
    faces the same episode. The scene is the run's env's (`scene_for`; `frame_every` for
    LunarLander's frames). `close(table)` adds the training scalars from the final record table
    (so they equal it exactly, also for a resumed run) and writes the file.
    """

    def __init__(self, path: str | os.PathLike, every: int = 100, agents: list[int] | None = None,
                 frame_every: int = 4):
        if not isinstance(every, int) or every <= 0:
            raise ValueError(f"every must be an integer > 0 (episodes between rollouts), got {every!r}")
        self.path, self.every, self.agents = check_recording_path(path), every, agents
        self.frame_every = _check_frame_every(frame_every)
        self.file = self.trainer = self.scene = None  # opened at the first callback, when the agents are known
        self.frame, self.next_stage, self.last_stage = 0, every, None

    def __call__(self, trainer, rows) -> None:
        if self.file is None:
            self._start(trainer)
        if int(trainer.episode_count.min()) >= self.next_stage:
            self.snapshot()
            self.next_stage += self.every

    def _start(self, trainer) -> None:
        c = trainer.config
        self.scene = scene_for(c.env, c.env_kwargs, self.frame_every)
        self.trainer, specs = trainer, trainer.specs
        if self.agents is None:
            first = {}
            for i, s in enumerate(specs):
                first.setdefault((s["msr"], s["eta"] if s["msr"] else None), i)
            self.agents = list(first.values())
        shown = next((i for i in self.agents if specs[i]["msr"]), self.agents[0])  # an MSR agent if any
        self.file = _RecordingFile(self.path, make_blueprint(specs[shown]["agent"], [s["agent"] for s in specs],
                                                             c.env, c.env_kwargs))
        for i in self.agents:
            log_static(self.file.rec, self.scene, specs[i]["agent"], specs[i]["msr"],
                       specs[i]["eta"] if specs[i]["msr"] else c.eta[0])
        self.next_stage = (int(trainer.episode_count.min()) // self.every + 1) * self.every

    def snapshot(self) -> list[Rollout]:
        """A greedy rollout of each recorded agent with its current network."""
        t = self.trainer
        c, stage = t.config, int(t.episode_count.min())
        specs = [t.specs[i] for i in self.agents]
        etas = [s["eta"] if s["msr"] else c.eta[0] for s in specs]
        rollouts = greedy_rollouts(t.dqn, self.agents, [s["agent"] for s in specs], etas, c.env, c.env_kwargs,
                                   seed=stage, episode=stage, frame_every=self.frame_every)
        for r in rollouts:
            self.frame = log_rollout(self.file.rec, r, self.frame, self.scene)
        self.last_stage = stage
        return rollouts

    def close(self, table: dict) -> Path | None:
        """Final rollouts and the training scalars; the file then appears under its name.
        Returns None when no training step ran (a finished run resumed)."""
        if self.file is None:
            return None
        if self.last_stage != int(self.trainer.episode_count.min()):
            self.snapshot()
        log_training(self.file.rec, table)
        return self.file.close()


def record_model(model_path: str | os.PathLike, out: str | os.PathLike, episodes: int = 5, seed: int = 0,
                 frame_every: int = 4) -> Path:
    """Record `episodes` greedy rollouts of a saved model (train --save-model) into `out` (.rrd),
    in the scene of the model's env.

    Rollout k resets its env with seed `seed + k`: in the UAV task and LunarLander each one is
    another episode; a greedy policy in the default maze (fixed start cell) repeats the same
    one (the seeds matter there with `random_start=True`).
    """
    from .train import load_model

    if not isinstance(episodes, int) or episodes <= 0:
        raise ValueError(f"episodes must be an integer > 0, got {episodes}")
    check_recording_path(out)
    dqn, spec, config = load_model(model_path)
    scene = scene_for(config.env, config.env_kwargs, frame_every)
    eta = spec["eta"] if spec["msr"] else config.eta[0]
    file = _RecordingFile(out, make_blueprint(spec["agent"], env=config.env, env_kwargs=config.env_kwargs))
    log_static(file.rec, scene, spec["agent"], spec["msr"], eta)
    frame = 0
    for k in range(episodes):
        (r,) = greedy_rollouts(dqn, [0], [spec["agent"]], [eta], config.env, config.env_kwargs, seed=seed + k,
                               episode=k, frame_every=frame_every)
        frame = log_rollout(file.rec, r, frame, scene)
    return file.close()


def read_recording(path: str | os.PathLike) -> dict[str, list]:
    """{entity path: [pyarrow RecordBatch, ...]} of a .rrd file (for checks and notebooks)."""
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    out: dict[str, list] = {}
    for chunk in RrdReader(path).store().stream().to_chunks():
        out.setdefault(str(chunk.entity_path), []).append(chunk.to_record_batch())
    return out


def rollouts_from_recording(path: str | os.PathLike, agent: str, frames: bool = False) -> list[dict]:
    """The rollouts of `agent` in a recording, read back: one dict per training stage, in order.

    Every env: `episode` (the stage), `raw` [T], `msr` [T], `saltation` [T] bool, `actions` [T]
    (where logged: recordings made before actions were logged lack them), `positions` [T + 1, 2].
    Maze: positions are int cells (row, col). UAV: positions float world (x, y), `headings`
    [T + 1] (radians), `target` [2]. LunarLander: positions the observation's (x, y), `states`
    [T + 1, 8] (`LunarScene.STATE`), `frame_steps` [F] (the states with a logged frame) and, with
    `frames=True`, `frames` [F, H, W, 3] uint8 (decoded JPEGs).
    """
    entities = read_recording(path)
    base = f"/rollouts/{agent}"
    if f"{base}/reward/raw" not in entities:
        raise ValueError(f"{path} has no rollouts of agent {agent!r}; it has "
                         f"{sorted({e.split('/')[2] for e in entities if e.startswith('/rollouts/')})}")
    scene = next((cls for cls in _SCENES if f"{base}/{cls.marker}" in entities), None)
    if scene is None:
        raise ValueError(f"{path} has rollouts of {agent!r} but none of the scenes of {SCENE_ENVS}")
    stages, _, raw = _series(entities[f"{base}/reward/raw"], "Scalars:scalars")
    _, _, msr = _series(entities[f"{base}/reward/msr"], "Scalars:scalars")
    mark_stages, mark_steps, _ = _series(entities.get(f"{base}/reward/saltation"), "Scalars:scalars")
    a_stages, _, actions = _series(entities.get(f"{base}/action"), "Scalars:scalars")
    drawn = scene.read(entities, base, frames)
    raw, msr, actions = np.array(raw), np.array(msr), np.array(actions)
    out = []
    for stage in dict.fromkeys(stages.tolist()):
        saltation = np.zeros((stages == stage).sum(), bool)
        saltation[mark_steps[mark_stages == stage] - 1] = True
        rollout = {"episode": stage, **drawn[stage], "raw": raw[stages == stage], "msr": msr[stages == stage],
                   "saltation": saltation}
        if len(a_stages):
            rollout["actions"] = actions[a_stages == stage].astype(np.int64)
        out.append(rollout)
    return out


def show(path: str | os.PathLike, width: int | str = "auto", height: int = 620):
    """Show a recording inline in a notebook with rerun's notebook viewer (offline assets).

    The viewer's data is not saved in the .ipynb; pair it with a static picture.
    """
    rr = _rr()
    from rerun.notebook import Viewer

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}: see README, 'How data/ was made'")
    rec = rr.RecordingStream("msr_tutorial")
    viewer = Viewer(width=width, height=height, recording=rec)
    viewer.display()
    rec.log_file_from_path(path)
    return viewer
