"""Rollout scenes: what each env draws of a greedy episode, in rerun (rerun-sdk 0.41) and on a
matplotlib axis.

A `Scene` says which per-state data a rollout keeps (`observe`, handed to `rollouts.rollout`),
labels a `rollouts.Episode` for a recording (`label`: agent, stage, the MSR series, the state it
draws), logs its fixed and per-frame entities under `rollouts/<agent>/scene/...`, gives its
blueprint view, reads them back from a recording and draws an episode on a matplotlib axis
(`draw`; `plots.plot_episode` adds the rewards):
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

import numpy as np

from . import checks
from .envs import ENV_IDS
from .rollouts import Episode, greedy_rollouts

__all__ = ["FRAME_DOWNSCALE", "FRAME_JPEG_QUALITY", "Scene", "MazeScene", "UAVScene", "LunarScene",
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
    envs) and what a recorded `Episode` holds (`label`), logs its fixed and per-frame entities
    under `rollouts/<agent>/`, gives its blueprint views, reads them back (`read`) and draws an
    episode on a matplotlib axis (`draw`). `scene_for(env)` picks the one for an env.
    """

    names: tuple[str, ...] = ()
    """Short env name (first) and Gymnasium id this scene draws."""
    marker = ""
    """An entity (under rollouts/<agent>/) only this scene logs: tells recordings apart."""
    side_by_side = True
    """`plots.plot_episode` puts the picture beside the rewards (False: above them)."""

    def __init__(self, env_kwargs: dict | None = None, frame_every: int = 4):
        self.env_kwargs = dict(env_kwargs or {})
        self.frame_every = checks.count(frame_every, "frame_every")

    def observe(self, env, obs: np.ndarray) -> dict[str, np.ndarray]:
        """What a rollout keeps of each state of the vector env `env`: {name: [n, ...]}."""
        return {"positions": env.positions}

    def rollout_kwargs(self) -> dict:
        """The keyword arguments of `rollouts.rollout` this scene's rollouts need."""
        return {"observe": self.observe}

    def label(self, episode: Episode, agent: str, stage: int, eta: float) -> Episode:
        """`episode` as agent `agent`'s at training stage `stage` is recorded (`Episode.labelled`)."""
        return episode.labelled(self.names[0], agent, stage, eta)

    def rollouts(self, dqn, agents: list[int], names: list[str], etas: list[float], seed: int = 0,
                 stage: int = 0) -> list[Episode]:
        """One greedy episode (ε = 0) for each agent index in `agents` of a batched `dqn`, every env
        reset with `seed` (see `rollouts.greedy_rollouts`), labelled (`label`) as agents `names` at
        training stage `stage`, their MSR series with `etas`."""
        episodes = greedy_rollouts(dqn, agents, self.names[0], self.env_kwargs, seed, **self.rollout_kwargs())
        return [self.label(e, name, stage, eta) for e, name, eta in zip(episodes, names, etas)]

    def log_static(self, rec, agent: str) -> None:
        """The scene's fixed parts, once per agent."""

    def log_state(self, rec, base: str, episode: Episode, t: int) -> None:
        """The scene at state t of `episode` (the frame's time is already set)."""
        raise NotImplementedError

    def draw(self, ax, episode: Episode) -> None:
        """The episode's picture on a matplotlib axis (the rewards are `plots.plot_reward_series`)."""
        raise NotImplementedError

    def views(self, base: str):
        """(the scene's 2-D view, [more series views]) for the rollouts tab."""
        import rerun.blueprint as rrb
        return rrb.Spatial2DView(origin=f"{base}/scene", name=f"rollout: {base.split('/')[-1]}"), []

    @classmethod
    def read(cls, entities: dict, base: str, frames: bool = False) -> dict[int, dict]:
        """{stage: the `Episode.state` of the episode read back (positions and more)}, and for
        scenes with frames, under "frames", {state index: image} (with `frames=True`)."""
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

    def log_state(self, rec, base: str, episode: Episode, t: int) -> None:
        rr = import_rerun()
        centers = episode.positions[: t + 1, ::-1] + 0.5  # (row, col) → (x, y) cell centres
        rec.log(f"{base}/scene/agent", rr.Boxes2D(centers=centers[t:], half_sizes=[[0.28, 0.28]], radii=0.1,
                                                  colors=[220, 0, 0]))
        rec.log(f"{base}/scene/path", rr.LineStrips2D([centers], colors=[220, 0, 0], radii=0.05))

    @classmethod
    def read(cls, entities: dict, base: str, frames: bool = False) -> dict[int, dict]:
        stages, _, boxes = read_series(entities[f"{base}/scene/agent"], "Boxes2D:centers")
        return {s: {"positions": (np.array(b) - 0.5)[:, ::-1].round().astype(int)}
                for s, b in _by_stage(stages, boxes).items()}

    def draw(self, ax, episode: Episode) -> None:
        """The maze (black obstacles, grid), the goal, the path from the start."""
        maze = self.maze
        h, w = maze.shape
        ax.imshow(np.where(maze.obstacle, 0.0, 1.0), cmap="gray", vmin=0, vmax=1, extent=(0, w, h, 0))
        ax.set_xticks(range(w + 1), minor=True)
        ax.set_yticks(range(h + 1), minor=True)
        ax.grid(which="minor", color="0.8", linewidth=0.5)
        ax.tick_params(which="both", length=0, labelbottom=False, labelleft=False)
        p = episode.positions + 0.5
        ax.plot(p[:, 1], p[:, 0], "-", color="tab:red", linewidth=2)
        ax.plot(p[0, 1], p[0, 0], "s", color="tab:red", markersize=10, label="start")
        ax.plot(maze.goal[1] + 0.5, maze.goal[0] + 0.5, "o", color="green", markersize=14, label="goal")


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

    def label(self, episode: Episode, agent: str, stage: int, eta: float) -> Episode:
        state = {k: v for k, v in episode.state.items() if k != "targets"}
        state["target"] = episode.state["targets"][0]  # fixed for the episode
        return episode.labelled(self.names[0], agent, stage, eta, state)

    def log_static(self, rec, agent: str) -> None:
        rr, s, circles = import_rerun(), self.uav.size, self.uav.obstacles
        base = f"rollouts/{agent}/scene"
        rec.log(f"{base}/arena", rr.LineStrips2D([[[0, 0], [s, 0], [s, s], [0, s], [0, 0]]], colors=[0, 0, 0],
                                                 radii=0.03, draw_order=0.0), static=True)
        rec.log(f"{base}/obstacles", rr.Points2D(self.screen(circles[:, :2]), radii=circles[:, 2],
                                                 colors=[110, 110, 110], draw_order=1.0), static=True)

    def log_state(self, rec, base: str, episode: Episode, t: int) -> None:
        rr, uav, sc = import_rerun(), self.uav, episode.state
        if t == 0:
            rec.log(f"{base}/scene/target", rr.Points2D(self.screen(sc["target"][None]), radii=uav.capture_radius,
                                                        colors=[0, 170, 0], labels="target", draw_order=2.0))
        pos, heading = self.screen(episode.positions[t]), sc["headings"][t]
        angles = heading + uav.beam_offsets
        ends = pos + (sc["beams"][t] * uav.radar_range)[:, None] * np.stack([np.cos(angles), -np.sin(angles)], -1)
        rec.log(f"{base}/scene/beams", rr.LineStrips2D([[pos, e] for e in ends], colors=[255, 170, 60], radii=0.02,
                                                       draw_order=3.0))
        rec.log(f"{base}/scene/path", rr.LineStrips2D([self.screen(episode.positions[: t + 1])], colors=[40, 90, 220],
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

    def draw(self, ax, episode: Episode) -> None:
        """The arena (y up, like the env's render), obstacles, the target's capture disc, the path
        and the final heading."""
        import matplotlib.pyplot as plt

        spec = self.uav
        ax.add_patch(plt.Rectangle((0, 0), spec.size, spec.size, fill=False, color="k"))
        for x, y, r in spec.obstacles:
            ax.add_patch(plt.Circle((x, y), r, color="0.45"))
        ax.add_patch(plt.Circle(episode.state["target"], spec.capture_radius, color="tab:green", alpha=0.6,
                                label="target"))
        p, h = episode.positions, episode.state["headings"]
        ax.plot(p[:, 0], p[:, 1], "-", color="tab:red", linewidth=2)
        ax.plot(*p[0], "o", color="tab:red", markersize=7, label="start")
        ax.arrow(*p[-1], 0.6 * np.cos(h[-1]), 0.6 * np.sin(h[-1]), head_width=0.25, color="tab:red")
        ax.set_xlim(-0.2, spec.size + 0.2)
        ax.set_ylim(-0.2, spec.size + 0.2)
        ax.set_aspect("equal")
        ax.tick_params(labelbottom=False, labelleft=False, length=0)
        ax.legend(loc="upper right", fontsize=8)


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

    side_by_side = False
    n_frames = 5
    """How many of an episode's frames `draw` shows (evenly spaced, the first and last among them)."""

    def label(self, episode: Episode, agent: str, stage: int, eta: float) -> Episode:
        state = {"positions": episode.obs[:, :2].astype(np.float64), "states": episode.obs}
        return episode.labelled(self.names[0], agent, stage, eta, state)

    def log_static(self, rec, agent: str) -> None:
        rr = import_rerun()
        for name in self.STATE:
            rec.log(f"rollouts/{agent}/state/{name}", rr.SeriesLines(names=name), static=True)

    def log_state(self, rec, base: str, episode: Episode, t: int) -> None:
        rr = import_rerun()
        frame = episode.frames.get(t)
        if frame is not None:
            rec.log(f"{base}/scene/frame", rr.Image(frame).compress(jpeg_quality=FRAME_JPEG_QUALITY))
        for name, value in zip(self.STATE, episode.state["states"][t].tolist()):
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
            out[s] = {"positions": states[:, :2], "states": states, "frames": {}}
            if frames:
                from PIL import Image

                out[s]["frames"] = {int(t): np.asarray(Image.open(io.BytesIO(bytes(b))).convert("RGB"))
                                    for b, st, t in zip(blobs, f_stages, f_steps) if st == s}
        return out

    def draw(self, ax, episode: Episode) -> None:
        """`n_frames` of the episode's frames side by side, each named by its step."""
        if not episode.frames:
            raise ValueError("the episode has no frames: read it with rollouts_from_recording(..., frames=True), "
                             "or run it with frame_every > 0 and render_mode='rgb_array'")
        steps = sorted(episode.frames)
        picks = [steps[k] for k in np.unique(np.linspace(0, len(steps) - 1, self.n_frames).round().astype(int))]
        images = [episode.frames[t] for t in picks]
        gap = np.full((images[0].shape[0], 8, 3), 255, np.uint8)
        strip = np.concatenate([part for img in images for part in (img, gap)][:-1], axis=1)
        ax.imshow(strip)
        width = images[0].shape[1] + gap.shape[1]
        ax.set_xticks([k * width + images[0].shape[1] / 2 for k in range(len(picks))], [f"step {t}" for t in picks])
        ax.set_yticks([])
        ax.tick_params(length=0)
        for side in ax.spines.values():
            side.set_visible(False)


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


