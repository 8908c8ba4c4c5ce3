"""Rollout scenes for rerun (rerun-sdk 0.41): what each env draws of a greedy rollout.

A `Scene` says which per-state data a rollout keeps (`observe`, handed to `rollouts.rollout`),
turns a `rollouts.Episode` into a `Rollout`, logs its fixed and per-frame entities under
`rollouts/<agent>/scene/...`, gives its blueprint view and reads them back from a recording:
- maze: `scene/{cells,grid,goal}` (static), `scene/{agent,path}`;
- UAV: `scene/{arena,obstacles}` (static), `scene/{target,uav,heading,path,beams}`, drawn y-up
  like the env's own render (rerun's 2-D view has y down, so a world point (x, y) is logged at
  (x, size − y));
- LunarLander: `scene/frame` (the env's rendered frame, downscaled, JPEG, every `frame_every`-th
  state plus the first and last) and `state/{x, y, vx, vy, angle, angular_velocity, left_leg,
  right_leg}` (the 8-dim observation per step).
`scene_for(env)` picks the scene of an env. rerun is imported only when something is logged.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field

import numpy as np

from . import checks
from .envs import ENV_IDS
from .msr import msr_reward
from .rollouts import Episode, greedy_rollouts

__all__ = ["FRAME_DOWNSCALE", "FRAME_JPEG_QUALITY", "Rollout", "Scene", "MazeScene", "UAVScene", "LunarScene",
           "SCENE_ENVS", "scene_for", "scene_in", "check_scene_env", "import_rerun", "read_series"]

FRAME_DOWNSCALE = 2
"""Rendered frames are shrunk by this factor (block mean): LunarLander's 600×400 → 300×200."""
FRAME_JPEG_QUALITY = 75
"""JPEG quality of logged frames (about 3.5 KB a LunarLander frame at 300×200)."""


def import_rerun():
    """The `rerun` module, set to serve the notebook viewer's assets locally (works offline)."""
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


def read_series(batches, component: str):
    """(episode [k], rollout_step [k], values) of one entity's temporal rows (its record batches from
    `record.read_recording`), in `frame` order."""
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


class Scene:
    """The per-env part of rollout recordings (the rest, rewards and Q bars, is shared).

    A scene runs greedy rollouts in its env (`rollouts`, through `rollouts.greedy_rollouts`),
    says what each state keeps (`observe`: {name: [n, ...]}, "positions" [n, 2] for the batched
    envs) and how an `Episode` becomes a `Rollout` (`to_rollout`), logs its fixed and per-frame
    entities under `rollouts/<agent>/`, gives its blueprint views and reads them back.
    `scene_for(env)` picks the one for an env.
    """

    names: tuple[str, ...] = ()
    """Short env name (first) and Gymnasium id this scene draws."""
    marker = ""
    """An entity (under rollouts/<agent>/) only this scene logs: tells recordings apart."""

    def __init__(self, env_kwargs: dict | None = None, frame_every: int = 4):
        self.env_kwargs = dict(env_kwargs or {})
        self.frame_every = checks.count(frame_every, "frame_every")

    def observe(self, env, obs: np.ndarray) -> dict[str, np.ndarray]:
        """What a rollout keeps of each state of the vector env `env`: {name: [n, ...]}."""
        return {"positions": env.positions}

    def rollout_kwargs(self) -> dict:
        """The keyword arguments of `rollouts.rollout` this scene's rollouts need."""
        return {"observe": self.observe}

    def to_rollout(self, episode: Episode, agent: str, stage: int, eta: float) -> Rollout:
        """The `Rollout` an episode of agent `agent` at training stage `stage` draws."""
        scene = {k: v for k, v in episode.state.items() if k != "positions"}
        return Rollout(agent=agent, episode=stage, positions=episode.state["positions"], actions=episode.actions,
                       raw_rewards=episode.raw_rewards, q_values=episode.values, eta=eta, success=episode.success,
                       scene=scene)

    def rollouts(self, dqn, agents: list[int], names: list[str], etas: list[float], seed: int = 0,
                 stage: int = 0) -> list[Rollout]:
        """One greedy episode (ε = 0) for each agent index in `agents` of a batched `dqn`, every env
        reset with `seed` (see `rollouts.greedy_rollouts`), as `Rollout`s named `names` at training
        stage `stage`, their MSR series with `etas`."""
        episodes = greedy_rollouts(dqn, agents, self.names[0], self.env_kwargs, seed, **self.rollout_kwargs())
        return [self.to_rollout(e, name, stage, eta) for e, name, eta in zip(episodes, names, etas)]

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

    def log_static(self, rec, agent: str) -> None:
        rr, maze = import_rerun(), self.maze
        h, w = maze.shape
        base = f"rollouts/{agent}/scene"
        cells = np.where(maze.obstacle[..., None], 0, 255).astype(np.uint8).repeat(3, axis=-1)
        rec.log(f"{base}/cells", rr.Image(cells, draw_order=-10.0), static=True)
        lines = [[[0, r], [w, r]] for r in range(h + 1)] + [[[c, 0], [c, h]] for c in range(w + 1)]
        rec.log(f"{base}/grid", rr.LineStrips2D(lines, colors=[200, 200, 200], radii=0.02), static=True)
        rec.log(f"{base}/goal", rr.Points2D([[maze.goal[1] + 0.5, maze.goal[0] + 0.5]], radii=0.4,
                                            colors=[0, 170, 0], labels="goal"), static=True)

    def log_state(self, rec, base: str, rollout: Rollout, t: int) -> None:
        rr = import_rerun()
        centers = rollout.positions[: t + 1, ::-1] + 0.5  # (row, col) → (x, y) cell centres
        rec.log(f"{base}/scene/agent", rr.Boxes2D(centers=centers[t:], half_sizes=[[0.28, 0.28]], radii=0.1,
                                                  colors=[220, 0, 0]))
        rec.log(f"{base}/scene/path", rr.LineStrips2D([centers], colors=[220, 0, 0], radii=0.05))

    @classmethod
    def read(cls, entities: dict, base: str, frames: bool = False) -> dict[int, dict]:
        stages, _, boxes = read_series(entities[f"{base}/scene/agent"], "Boxes2D:centers")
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

    def observe(self, env, obs: np.ndarray) -> dict[str, np.ndarray]:
        from .envs.uav import radar

        pos, heading = env.positions, env.headings
        return {"positions": pos, "headings": heading, "beams": radar(self.uav, pos, heading), "targets": env.targets}

    def to_rollout(self, episode: Episode, agent: str, stage: int, eta: float) -> Rollout:
        rollout = super().to_rollout(episode, agent, stage, eta)
        rollout.scene["target"] = rollout.scene.pop("targets")[0]  # fixed for the episode
        return rollout

    def log_static(self, rec, agent: str) -> None:
        rr, s, circles = import_rerun(), self.uav.size, self.uav.obstacles
        base = f"rollouts/{agent}/scene"
        rec.log(f"{base}/arena", rr.LineStrips2D([[[0, 0], [s, 0], [s, s], [0, s], [0, 0]]], colors=[0, 0, 0],
                                                 radii=0.03, draw_order=0.0), static=True)
        rec.log(f"{base}/obstacles", rr.Points2D(self.screen(circles[:, :2]), radii=circles[:, 2],
                                                 colors=[110, 110, 110], draw_order=1.0), static=True)

    def log_state(self, rec, base: str, rollout: Rollout, t: int) -> None:
        rr, uav, sc = import_rerun(), self.uav, rollout.scene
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

        stages, _, pts = read_series(entities[f"{base}/scene/uav"], "Points2D:positions")
        t_stages, _, targets = read_series(entities[f"{base}/scene/target"], "Points2D:positions")
        a_stages, _, arrows = read_series(entities[f"{base}/scene/heading"], "Arrows2D:vectors")
        target = dict(zip(t_stages.tolist(), targets))
        heads = _by_stage(a_stages, arrows)
        return {s: {"positions": unflip(p), "target": unflip([target[s]])[0],
                    "headings": np.arctan2([-v[1] for v in heads[s]], [v[0] for v in heads[s]])}
                for s, p in _by_stage(stages, pts).items()}


class LunarScene(Scene):
    """LunarLander: the env's own rendered frames (downscaled, JPEG, every `frame_every`-th
    state plus the first and last, so a 1000-step rollout is about 1 MB) and the lander's state
    per step as scalars. Its saltations: leg contact +10, crash −100, coming to rest +100."""

    names = ("lunar", ENV_IDS["lunar"])
    marker = "state/x"
    STATE = ("x", "y", "vx", "vy", "angle", "angular_velocity", "left_leg", "right_leg")
    """The 8-dim observation, in order (legs: 1 while in ground contact)."""

    def rollout_kwargs(self) -> dict:
        return {"frame_every": self.frame_every, "frame_downscale": FRAME_DOWNSCALE, "render_mode": "rgb_array"}

    def to_rollout(self, episode: Episode, agent: str, stage: int, eta: float) -> Rollout:
        return Rollout(agent=agent, episode=stage, positions=episode.obs[:, :2].astype(np.float64),
                       actions=episode.actions, raw_rewards=episode.raw_rewards, q_values=episode.values, eta=eta,
                       success=episode.success, scene={"states": episode.obs, "frames": episode.frames})

    def log_static(self, rec, agent: str) -> None:
        rr = import_rerun()
        for name in self.STATE:
            rec.log(f"rollouts/{agent}/state/{name}", rr.SeriesLines(names=name), static=True)

    def log_state(self, rec, base: str, rollout: Rollout, t: int) -> None:
        rr = import_rerun()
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
        columns = [read_series(entities[f"{base}/state/{name}"], "Scalars:scalars") for name in cls.STATE]
        stages = columns[0][0]
        f_stages, f_steps, blobs = read_series(entities.get(f"{base}/scene/frame"), "EncodedImage:blob")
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


def scene_in(entities: dict, base: str) -> type[Scene] | None:
    """The scene class whose entities a recording (`record.read_recording`) holds under `base`
    (`/rollouts/<agent>`), or None."""
    return next((cls for cls in _SCENES if f"{base}/{cls.marker}" in entities), None)


def check_scene_env(env: str) -> None:
    if env not in SCENE_ENVS:
        raise ValueError(f"env must be one of {SCENE_ENVS} to record rollouts (no other env has a scene), "
                         f"got {env!r}")


def scene_for(env: str = "maze", env_kwargs: dict | None = None, frame_every: int = 4) -> Scene:
    """The scene of `env` (a short name or Gymnasium id from `SCENE_ENVS`), for `env_kwargs`.
    `frame_every`: states between logged frames (LunarLander)."""
    check_scene_env(env)
    return next(cls for cls in _SCENES if env in cls.names)(env_kwargs, frame_every)


