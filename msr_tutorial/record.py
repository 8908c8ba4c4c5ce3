"""rerun recordings (rerun-sdk 0.41) of training runs and greedy rollouts.

A recording holds two kinds of data, each under its own entity paths:

- training scalars per agent, on the timelines `episode` and `global_step`, read straight from
  the record table: `agents/<agent>/charts/episodic_return` (raw reward),
  `.../charts/hit_rate`, `.../charts/epsilon`, `.../losses/td_loss`, `.../msr/modified_share`;
- greedy rollouts (ε = 0) as 2-D scenes, on the timeline `frame` (unique across all rollouts
  of a file) plus `episode` (the training stage) and `rollout_step`:
  `rollouts/<agent>/scene/...` (grid, obstacles, goal, agent, path),
  `rollouts/<agent>/reward/raw` and `.../reward/msr` (what MSR would store; the raw reward is
  the environment's), `.../reward/saltation` (markers where MSR changes the reward) and
  `rollouts/<agent>/q_values` (a bar chart of Q(s, ·) per step).

Styling is logged once as static data, and `make_blueprint` lays out scene and series side by
side; `Recorder` is a training callback (`train(..., callbacks=[recorder])`). Files are written
under a temporary name and renamed when complete.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .msr import msr_reward

__all__ = ["Rollout", "Recorder", "greedy_rollouts", "log_training", "log_rollout", "make_blueprint",
           "record_model", "check_recording_path", "check_scene_env", "read_recording", "rollouts_from_recording",
           "show"]

RAW, MSR_COLOR, MARK = [31, 119, 180], [255, 127, 14], [214, 39, 40]
SCALARS = {  # entity under agents/<agent>/ → record table column (or derived)
    "charts/episodic_return": "raw_return",
    "charts/hit_rate": "hit_rate",
    "charts/epsilon": "epsilon",
    "losses/td_loss": "td_loss",
    "msr/modified_share": "modified_share",
}


def _rr():
    os.environ.setdefault("RERUN_NOTEBOOK_ASSET", "serve-local")
    import rerun as rr
    return rr


@dataclass
class Rollout:
    """One greedy episode of one agent: what a scene and its series are drawn from.

    positions [T + 1, 2] (cells, start included), actions [T], raw_rewards [T] (the env's),
    q_values [T, n_actions] (at each step's state), eta (for the MSR series), episode (the
    training stage it was taken at), success.
    """

    agent: str
    episode: int
    positions: np.ndarray
    actions: np.ndarray
    raw_rewards: np.ndarray
    q_values: np.ndarray
    eta: float
    success: bool
    msr_rewards: np.ndarray = field(init=False)
    saltation: np.ndarray = field(init=False)

    def __post_init__(self):
        prev = np.r_[np.nan, self.raw_rewards[:-1]]  # the first step has no previous reward
        self.msr_rewards, self.saltation = msr_reward(self.raw_rewards, prev, self.eta, return_mask=True)

    @property
    def steps(self) -> int:
        return len(self.actions)


SCENE_ENVS = ("maze", "msr_tutorial/GridMaze-v0")
"""Envs with a rollout scene (the UAV and LunarLander issues add theirs)."""


def check_scene_env(env: str) -> None:
    if env not in SCENE_ENVS:
        raise ValueError(f"env must be one of {SCENE_ENVS} to record rollouts (other envs add their scenes), "
                         f"got {env!r}")


def greedy_rollouts(dqn, agents: list[int], names: list[str], etas: list[float], env: str = "maze",
                    env_kwargs: dict | None = None, seed: int = 0, episode: int = 0) -> list[Rollout]:
    """Run one greedy episode (ε = 0) for each agent index in `agents`, all in one batch.

    Only the maze has a scene so far; its batched env gives the cells of the agents.
    """
    check_scene_env(env)
    from .envs.maze import BatchedGridMaze

    n = len(agents)
    batch = BatchedGridMaze(n, **(env_kwargs or {}))
    obs = batch.reset([seed + k for k in range(n)])
    positions, actions, rewards, qs = [batch.positions], [], [], []
    done = np.zeros(n, bool)
    ended_at = np.full(n, -1)
    success = np.zeros(n, bool)
    idx = np.asarray(agents)
    while not done.all():
        q = _agent_q(dqn, idx, obs)
        a = q.argmax(axis=1)
        obs, r, term, trunc, info = batch.step(a)
        for lst, v in ((positions, batch.positions), (actions, a), (rewards, r), (qs, q)):
            lst.append(v)
        new = (term | trunc) & ~done
        ended_at[new] = len(actions)
        success[new] = info["success"][new]
        done |= new
    P, A, R, Q = np.stack(positions), np.stack(actions), np.stack(rewards), np.stack(qs)
    return [Rollout(names[k], episode, P[: ended_at[k] + 1, k], A[: ended_at[k], k], R[: ended_at[k], k],
                    Q[: ended_at[k], k], etas[k], bool(success[k])) for k in range(n)]


def _agent_q(dqn, idx: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Q-values [len(idx), n_actions] of the agents `idx` of a batched DQN at their own obs."""
    full = np.zeros((dqn.q_network.n_agents, obs.shape[1]), np.float32)
    full[idx] = obs
    return dqn.q_values(full)[idx]


def log_maze_static(rec, maze, agent: str, msr: bool = True, eta: float = 2.0) -> None:
    """The maze's fixed parts, once: the cells as an image (one pixel per cell, so cell (r, c)
    covers [c, c+1] × [r, r+1]: white free, black obstacles), grid lines, the goal (green); and
    the series styles. For an agent without MSR (`msr=False`) the MSR series is labelled as what
    MSR with `eta` would store: its replay stores the raw reward."""
    rr = _rr()
    h, w = maze.shape
    base = f"rollouts/{agent}/scene"
    cells = np.where(maze.obstacle[..., None], 0, 255).astype(np.uint8).repeat(3, axis=-1)
    rec.log(f"{base}/cells", rr.Image(cells, draw_order=-10.0), static=True)
    lines = [[[0, r], [w, r]] for r in range(h + 1)] + [[[c, 0], [c, h]] for c in range(w + 1)]
    rec.log(f"{base}/grid", rr.LineStrips2D(lines, colors=[200, 200, 200], radii=0.02), static=True)
    rec.log(f"{base}/goal", rr.Points2D([[maze.goal[1] + 0.5, maze.goal[0] + 0.5]], radii=0.4,
                                        colors=[0, 170, 0], labels="goal"), static=True)
    msr_label = f"MSR reward (stored, η={eta:g})" if msr else f"what MSR (η={eta:g}) would store"
    for name, color, label in (("raw", RAW, "raw reward (env)"), ("msr", MSR_COLOR, msr_label)):
        rec.log(f"rollouts/{agent}/reward/{name}", rr.SeriesLines(colors=color, names=label), static=True)
    rec.log(f"rollouts/{agent}/reward/saltation", rr.SeriesPoints(colors=MARK, names="saltation (MSR changes it)",
                                                                  markers="circle", marker_sizes=6), static=True)


def log_rollout(rec, rollout: Rollout, first_frame: int) -> int:
    """Log one rollout from `first_frame` on; returns the next frame.

    Frame t shows the state s_t (agent box, path so far) and its Q(s_t, ·); for t ≥ 1 also the
    reward of the step that led to it (raw, MSR, a saltation mark). The last frame is the end
    state: its Q bars are cleared.
    """
    rr = _rr()
    base = f"rollouts/{rollout.agent}"
    centers = rollout.positions[:, ::-1] + 0.5  # (row, col) → (x, y) cell centres
    for t in range(rollout.steps + 1):
        rec.set_time("frame", sequence=first_frame + t)
        rec.set_time("rollout_step", sequence=t)
        rec.set_time("episode", sequence=rollout.episode)
        rec.log(f"{base}/scene/agent", rr.Boxes2D(centers=centers[t:t + 1], half_sizes=[[0.28, 0.28]],
                                                  radii=0.1, colors=[220, 0, 0]))
        rec.log(f"{base}/scene/path", rr.LineStrips2D([centers[: t + 1]], colors=[220, 0, 0], radii=0.05))
        if t < rollout.steps:
            rec.log(f"{base}/q_values", rr.BarChart(rollout.q_values[t]))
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


def make_blueprint(agent: str, agents: list[str] | None = None):
    """Default layout. Tab "rollouts": `agent`'s rollout scene beside its raw vs MSR reward series
    and Q-values, on the `frame` timeline (opened first). Tab "training", when `agents` are
    given: their episodic return and hit rate, which live on the `episode` timeline."""
    import rerun.blueprint as rrb

    base = f"rollouts/{agent}"
    rollouts = rrb.Horizontal(
        rrb.Spatial2DView(origin=f"{base}/scene", name=f"rollout: {agent}"),
        rrb.Vertical(rrb.TimeSeriesView(origin=f"{base}/reward", name="reward: raw vs MSR"),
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
    at the end. `close(table)` adds the training scalars from the final record table (so they
    equal it exactly, also for a resumed run) and writes the file.
    """

    def __init__(self, path: str | os.PathLike, every: int = 100, agents: list[int] | None = None):
        if not isinstance(every, int) or every <= 0:
            raise ValueError(f"every must be an integer > 0 (episodes between rollouts), got {every!r}")
        self.path, self.every, self.agents = check_recording_path(path), every, agents
        self.file = self.trainer = None  # opened at the first callback, when the agents are known
        self.frame, self.next_stage, self.last_stage = 0, every, None

    def __call__(self, trainer, rows) -> None:
        if self.file is None:
            self._start(trainer)
        if int(trainer.episode_count.min()) >= self.next_stage:
            self.snapshot()
            self.next_stage += self.every

    def _start(self, trainer) -> None:
        from .envs.maze import make_maze

        check_scene_env(trainer.config.env)
        self.trainer, specs = trainer, trainer.specs
        if self.agents is None:
            first = {}
            for i, s in enumerate(specs):
                first.setdefault((s["msr"], s["eta"] if s["msr"] else None), i)
            self.agents = list(first.values())
        shown = next((i for i in self.agents if specs[i]["msr"]), self.agents[0])  # an MSR agent if any
        self.file = _RecordingFile(self.path, make_blueprint(specs[shown]["agent"], [s["agent"] for s in specs]))
        maze, c = make_maze(**trainer.config.env_kwargs), trainer.config
        for i in self.agents:
            log_maze_static(self.file.rec, maze, specs[i]["agent"], specs[i]["msr"],
                            specs[i]["eta"] if specs[i]["msr"] else c.eta[0])
        self.next_stage = (int(trainer.episode_count.min()) // self.every + 1) * self.every

    def snapshot(self) -> list[Rollout]:
        """A greedy rollout of each recorded agent with its current network."""
        t = self.trainer
        c, stage = t.config, int(t.episode_count.min())
        specs = [t.specs[i] for i in self.agents]
        etas = [s["eta"] if s["msr"] else c.eta[0] for s in specs]
        rollouts = greedy_rollouts(t.dqn, self.agents, [s["agent"] for s in specs], etas, c.env, c.env_kwargs,
                                   seed=stage, episode=stage)
        for r in rollouts:
            self.frame = log_rollout(self.file.rec, r, self.frame)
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


def record_model(model_path: str | os.PathLike, out: str | os.PathLike, episodes: int = 5, seed: int = 0) -> Path:
    """Record `episodes` greedy rollouts of a saved model (train --save-model) into `out` (.rrd).

    Rollout k resets its env with seed `seed + k`. A greedy policy in the default maze (fixed
    start cell) repeats the same episode; the seeds matter with `random_start=True`.
    """
    from .envs.maze import make_maze
    from .train import load_model

    if episodes <= 0:
        raise ValueError(f"episodes must be an integer > 0, got {episodes}")
    check_recording_path(out)
    dqn, spec, config = load_model(model_path)
    check_scene_env(config.env)
    eta = spec["eta"] if spec["msr"] else config.eta[0]
    file = _RecordingFile(out, make_blueprint(spec["agent"]))
    log_maze_static(file.rec, make_maze(**config.env_kwargs), spec["agent"], spec["msr"], eta)
    frame = 0
    for k in range(episodes):
        (r,) = greedy_rollouts(dqn, [0], [spec["agent"]], [eta], config.env, config.env_kwargs, seed=seed + k,
                               episode=k)
        frame = log_rollout(file.rec, r, frame)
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


def _values(batches, component: str, timeline: str):
    """(timeline values [k], component values [k]) of one entity, over its record batches."""
    times, vals = [], []
    for b in batches:
        if component in b.schema.names:
            times += b.column(timeline).to_pylist()
            vals += [v[0] if isinstance(v, list) and len(v) == 1 else v for v in b.column(component).to_pylist()]
    return np.array(times), vals


def rollouts_from_recording(path: str | os.PathLike, agent: str) -> list[dict]:
    """The rollouts of `agent` in a recording, read back: one dict per training stage with
    `episode`, `positions` [T + 1, 2] (row, col), `raw` [T], `msr` [T], `saltation` [T] bool."""
    entities = read_recording(path)
    base = f"/rollouts/{agent}"
    if f"{base}/reward/raw" not in entities:
        raise ValueError(f"{path} has no rollouts of agent {agent!r}; it has "
                         f"{sorted({e.split('/')[2] for e in entities if e.startswith('/rollouts/')})}")
    stages, raw = _values(entities[f"{base}/reward/raw"], "Scalars:scalars", "episode")
    _, msr = _values(entities[f"{base}/reward/msr"], "Scalars:scalars", "episode")
    box_stages, boxes = _values(entities[f"{base}/scene/agent"], "Boxes2D:centers", "episode")
    mark_stages, _ = _values(entities.get(f"{base}/reward/saltation", []), "Scalars:scalars", "episode")
    mark_steps, _ = _values(entities.get(f"{base}/reward/saltation", []), "Scalars:scalars", "rollout_step")
    raw, msr, boxes = np.array(raw), np.array(msr), np.array(boxes)
    out = []
    for stage in dict.fromkeys(stages.tolist()):
        saltation = np.zeros((stages == stage).sum(), bool)
        saltation[mark_steps[mark_stages == stage].astype(int) - 1] = True
        out.append({"episode": stage, "positions": (boxes[box_stages == stage] - 0.5)[:, ::-1].round().astype(int),
                    "raw": raw[stages == stage], "msr": msr[stages == stage], "saltation": saltation})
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
