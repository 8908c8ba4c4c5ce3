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
  (the greedy action taken there). The env's *scene* (`scenes.py`) runs the rollouts and adds
  its own part: the maze's cells and agent, the UAV arena with its beams, LunarLander's frames
  and state.

Styling is logged once as static data, and `make_blueprint` lays out scene and series side by
side; `Recorder` is a training callback (`train(..., callbacks=[recorder])`). Files are written
under a temporary name and renamed when complete. `rollouts_from_recording` reads rollouts back
(for static pictures and checks).
"""

from __future__ import annotations

import contextlib
import errno
import functools
import gzip
import hashlib
import io
import os
import shutil
import struct
import sys
import zlib
from pathlib import Path

import numpy as np

from . import checks
from .records import atomic_write_bytes
from .rollouts import Episode
from .scenes import (
    SCENE_ENVS,
    Scene,
    import_rerun,
    read_series,
    scene_for,
    scene_in,
)

__all__ = ["Recorder", "log_training", "log_static", "log_rollout", "make_blueprint", "record_model",
           "check_recording_path", "check_recording_file", "read_recording", "rollouts_from_recording", "show",
           "viewer_wasm_gz"]

RAW, MSR_COLOR, MARK = [31, 119, 180], [255, 127, 14], [214, 39, 40]
SCALARS = {  # entity under agents/<agent>/ → record table column (or derived)
    "charts/episodic_return": "raw_return",
    "charts/hit_rate": "hit_rate",
    "charts/epsilon": "epsilon",
    "losses/td_loss": "td_loss",
    "msr/modified_share": "modified_share",
}


def log_static(rec, scene: Scene, agent: str, msr: bool = True, eta: float = 2.0) -> None:
    """An agent's fixed parts, once: the scene's, and the series styles. For an agent without MSR
    (`msr=False`) the MSR series is labelled as what MSR with `eta` would store: its replay stores
    the raw reward."""
    rr = import_rerun()
    scene.log_static(rec, agent)
    msr_label = f"MSR reward (stored, η={eta:g})" if msr else f"what MSR (η={eta:g}) would store"
    for name, color, label in (("raw", RAW, "raw reward (env)"), ("msr", MSR_COLOR, msr_label)):
        rec.log(f"rollouts/{agent}/reward/{name}", rr.SeriesLines(colors=color, names=label), static=True)
    rec.log(f"rollouts/{agent}/reward/saltation", rr.SeriesPoints(colors=MARK, names="saltation (MSR changes it)",
                                                                  markers="circle", marker_sizes=6), static=True)


def log_rollout(rec, episode: Episode, first_frame: int, scene: Scene) -> int:
    """Log one labelled episode (`Scene.label`) from `first_frame` on, its scene drawn by `scene`
    (`scene_for(env)`); returns the next frame.

    Frame t shows the state s_t (the scene) and its Q(s_t, ·) and greedy action; for t ≥ 1 also
    the reward of the step that led to it (raw, MSR, a saltation mark). The last frame is the
    end state: its Q bars are cleared.
    """
    rr = import_rerun()
    base = f"rollouts/{episode.agent}"
    for t in range(episode.steps + 1):
        rec.set_time("frame", sequence=first_frame + t)
        rec.set_time("rollout_step", sequence=t)
        rec.set_time("episode", sequence=episode.stage)
        scene.log_state(rec, base, episode, t)
        if t < episode.steps:
            rec.log(f"{base}/q_values", rr.BarChart(episode.values[t]))
            rec.log(f"{base}/action", rr.Scalars(float(episode.actions[t])))
        else:
            rec.log(f"{base}/q_values", rr.Clear(recursive=False))
        if t == 0:
            continue
        s = t - 1  # the step that led here
        rec.log(f"{base}/reward/raw", rr.Scalars(episode.raw_rewards[s]))
        rec.log(f"{base}/reward/msr", rr.Scalars(episode.msr_rewards[s]))
        if episode.saltation[s]:
            rec.log(f"{base}/reward/saltation", rr.Scalars(episode.msr_rewards[s]))
    return first_frame + episode.steps + 1


def log_training(rec, table) -> None:
    """The record table's per-episode scalars, per agent, in bulk (`send_columns`). `table`: the
    record table, a pandas DataFrame (or a dict of column arrays)."""
    rr = import_rerun()
    table = {c: np.asarray(table[c]) for c in ("agent", "episode", "global_step", "raw_return", "hit_rate",
                                                "epsilon", "td_loss", "msr_modified", "steps")}
    for agent in dict.fromkeys(table["agent"].tolist()):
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
    if path.is_dir():
        raise ValueError(f"cannot write the recording {str(path)!r}: it is a directory; give a file name "
                         f"ending in .rrd")
    return path


RRD_HEADER, RRD_FOOTER = b"RRF2", b"RRF2FOOT"
"""How an .rrd file of rerun 0.41 begins, and the marker of its footer (written last, at disconnect)."""


def check_recording_file(path: str | os.PathLike, complete: bool = False) -> Path:
    """`path` if it is a readable rerun recording (it begins with the .rrd header, and with
    `complete`, it ends with the footer rerun writes last); else one clear error naming it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    try:
        with open(path, "rb") as f:
            head = f.read(len(RRD_HEADER))
            f.seek(max(0, path.stat().st_size - 16))
            tail = f.read()
    except OSError as e:
        raise ValueError(f"the recording {path} cannot be read: {e.strerror or e}") from None
    if head != RRD_HEADER:
        raise ValueError(f"{path} is not a rerun recording (.rrd): it does not begin with the .rrd header; "
                         f"remake it (see README, 'How data/ was made')")
    if complete and RRD_FOOTER not in tail:
        raise ValueError(f"the recording {path} is incomplete (no .rrd footer: cut short, e.g. by a full disk or a "
                         f"copy); remake it (see README, 'How data/ was made')")
    return path


RECORDING_MIN_FREE = 16 * 2**20
"""Free space a recording's folder must have before one is written (our largest, LunarLander's
with frames, is under 8 MB). On a disk with a few KB left, rerun 0.41's file writer can block
without end and ignore Ctrl-C and SIGTERM, so the room is checked up front, not found missing."""


def check_recording_room(path: Path) -> None:
    """An OSError (ENOSPC) naming `path` unless its folder has `RECORDING_MIN_FREE` bytes free."""
    free = shutil.disk_usage(path.parent).free
    if free < RECORDING_MIN_FREE:  # rerun's file writer can hang, deaf to signals, on a disk that fills
        raise OSError(errno.ENOSPC, f"only {free / 2**20:.1f} MiB free, and a recording needs at least "
                                    f"{RECORDING_MIN_FREE // 2**20} MiB of room", str(path))


class _RecordingFile:
    """A recording stream written to `path` through a temporary file, renamed on `close()` only
    after rerun has flushed it and it reads back whole (header and footer), so an interrupted run
    or a full disk never leaves a half-written .rrd under the final name. `discard()` removes the
    temporary file (on errors and Ctrl-C); a stale one from a killed process is replaced on the next
    start."""

    def __init__(self, path: str | os.PathLike, blueprint):
        from .locks import exclusive

        self.path = check_recording_path(path)
        self.tmp = self.path.with_name(f".{self.path.name}.partial")
        # One writer per recording: a second one would remove (or write into) this one's partial file.
        self._lock = contextlib.ExitStack()
        self._lock.enter_context(exclusive(self.path, "the recording"))
        try:
            self._open(blueprint)
        except BaseException:
            self._lock.close()
            raise

    def _open(self, blueprint) -> None:
        self.tmp.unlink(missing_ok=True)
        check_recording_room(self.path)
        self.rec = import_rerun().RecordingStream("msr_tutorial")
        try:
            self.rec.save(self.tmp, default_blueprint=blueprint)
        except RuntimeError as e:  # rerun's file writer: e.g. no space left for the first messages
            self.discard()
            code = errno.ENOSPC if "No space left" in str(e) else errno.EIO
            raise OSError(code, f"the recording cannot be written ({str(e).splitlines()[0]})", str(self.path)) \
                from None

    def close(self) -> Path:
        try:
            self.rec.flush()  # raises where rerun's file writer failed (a full disk)
            self.rec.disconnect()
            check_recording_file(self.tmp, complete=True)
        except (RuntimeError, ValueError, FileNotFoundError):
            with contextlib.suppress(Exception):
                self.rec.disconnect()
            self.tmp.unlink(missing_ok=True)
            self._lock.close()
            raise OSError(errno.EIO, "the recording was not completely written (a full disk?)", str(self.path)) \
                from None
        os.replace(self.tmp, self.path)
        self._lock.close()
        return self.path

    def discard(self) -> None:
        with contextlib.suppress(Exception):
            self.rec.disconnect()
        self.tmp.unlink(missing_ok=True)
        self._lock.close()


def _plain(value):
    """A rollout's data as tensors and plain containers (a stage file is read weights-only)."""
    import torch

    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value))
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _numpy(value):
    import torch

    if isinstance(value, torch.Tensor):
        return value.numpy()
    if isinstance(value, dict):
        return {k: _numpy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_numpy(v) for v in value]
    return value


_EPISODE_FIELDS = ("env_index", "env_seed", "actions", "raw_rewards", "success", "terminated", "truncated", "values",
                   "state", "frames", "env", "agent", "stage", "eta", "msr_rewards", "saltation")
"""What a stage file keeps of each labelled `Episode` (not its observations: the scene's state has what it draws)."""
STAGES_FORMAT = "msr_tutorial.rollouts/2"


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
        self.every = checks.count(every, "record_every (--record-every)")
        self.path, self.agents = check_recording_path(path), agents
        check_recording_room(self.path)  # up front, before any training (checked again when the file opens)
        self.frame_every = checks.count(frame_every, "frame_every")
        self.file = self.trainer = self.scene = None  # opened at the first callback, when the agents are known
        self.frame, self.next_stage, self.last_stage = 0, every, None
        # Each stage's rollouts are also kept in a file of their own until the recording is written,
        # so that a run resumed from a checkpoint still records the stages from before the interruption.
        self.stages = self.path.with_name(f".{self.path.name}.stages")

    def __call__(self, trainer, rows) -> None:
        if self.file is None:
            self._start(trainer)
        if int(trainer.episode_count.min()) >= self.next_stage:
            self.snapshot()
            self.next_stage += self.every

    def _start(self, trainer) -> None:
        self.trainer = trainer
        start = getattr(trainer, "resumed_episodes", 0)  # 0, or the checkpoint's slowest agent's episodes
        self._open(trainer.config, trainer.specs, start)
        # The first stage after the (re)start: counted from the checkpoint, not from the first
        # callback's count, which may already stand on a stage that is still to be taken.
        self.next_stage = (start // self.every + 1) * self.every

    def _open(self, c, specs, upto: int) -> None:
        """Open the file, log the static parts and the stages saved up to `upto` episodes."""
        self.scene = scene_for(c.env, c.env_kwargs, self.frame_every)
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
        self._replay_saved_stages(upto)

    def _replay_saved_stages(self, upto: int) -> None:
        """Log the rollouts saved before a resume (the stages up to the checkpoint's, `upto`);
        stage files beyond it (taken after the checkpoint, before the kill) are dropped: the
        resumed run takes those stages again."""
        from .checkpoints import read_checked

        if upto == 0:
            shutil.rmtree(self.stages, ignore_errors=True)
        self.stages.mkdir(exist_ok=True)
        for f in sorted(self.stages.glob("stage_*.pt")):
            stage = int(f.stem.split("_")[1])
            if stage > upto:
                f.unlink()
                continue
            state = read_checked(f, "saved rollouts", f"delete {self.stages} and the run's checkpoint.pt, and rerun")
            if not (isinstance(state, dict) and state.get("format") == STAGES_FORMAT):
                raise ValueError(f"{f} does not hold rollouts of this version; delete {self.stages} and the run's "
                                 f"checkpoint.pt, and rerun")
            for fields in _numpy(state["rollouts"]):
                self.frame = log_rollout(self.file.rec, Episode(obs=None, **fields), self.frame, self.scene)
            self.last_stage = stage

    def snapshot(self) -> list[Episode]:
        """A greedy rollout of each recorded agent with its current network."""
        t = self.trainer
        c, stage = t.config, int(t.episode_count.min())
        specs = [t.specs[i] for i in self.agents]
        etas = [s["eta"] if s["msr"] else c.eta[0] for s in specs]
        rollouts = self.scene.rollouts(t.dqn, self.agents, [s["agent"] for s in specs], etas, seed=stage, stage=stage)
        for r in rollouts:
            self.frame = log_rollout(self.file.rec, r, self.frame, self.scene)
        from .checkpoints import write_checked

        write_checked(self.stages / f"stage_{stage:09d}.pt", {"format": STAGES_FORMAT, "rollouts": [
            {k: _plain(getattr(r, k)) for k in _EPISODE_FIELDS} for r in rollouts]})
        self.last_stage = stage
        return rollouts

    def close(self, table, config=None) -> Path | None:
        """Final rollouts and the training scalars; the file then appears under its name.

        When no training step ran (a finished run resumed) the recording is made from the stages
        saved beside it, if a failed write (a full disk) left them and `config` (the run's) is
        given; else returns None."""
        if self.file is None:
            if config is None or not list(self.stages.glob("stage_*.pt")):
                return None
            self._open(config, config.agents(), upto=2**62)
        elif self.last_stage != int(self.trainer.episode_count.min()):
            self.snapshot()
        log_training(self.file.rec, table)
        path = self.file.close()
        shutil.rmtree(self.stages, ignore_errors=True)
        return path

    def discard(self) -> None:
        """The run failed or was interrupted: remove the partial file. The saved stages stay for a
        resume, unless the run has no checkpoints to resume from."""
        if self.file is not None:
            self.file.discard()
        if self.trainer is None or not self.trainer.config.checkpoint_every:
            shutil.rmtree(self.stages, ignore_errors=True)


def record_model(model_path: str | os.PathLike, out: str | os.PathLike, episodes: int = 5, seed: int = 0,
                 frame_every: int = 4) -> Path:
    """Record `episodes` greedy rollouts of a saved model (train --save-model) into `out` (.rrd),
    in the scene of the model's env.

    Rollout k resets its env with seed `seed + k`: in the UAV task and LunarLander each one is
    another episode; a greedy policy in the default maze (fixed start cell) repeats the same
    one (the seeds matter there with `random_start=True`).
    """
    from .checkpoints import load_model

    episodes = checks.count(episodes, "episodes")
    seed = checks.seed(seed, "seed")
    if seed + episodes - 1 > checks.MAX_SEED:
        raise ValueError(f"seed + episodes - 1 must be at most {checks.MAX_SEED} (rollout k resets with seed + k), "
                         f"got {seed} + {episodes} - 1")
    check_recording_path(out)
    dqn, spec, config = load_model(model_path)
    scene = scene_for(config.env, config.env_kwargs, frame_every)
    eta = spec["eta"] if spec["msr"] else config.eta[0]
    file = _RecordingFile(out, make_blueprint(spec["agent"], env=config.env, env_kwargs=config.env_kwargs))
    try:
        log_static(file.rec, scene, spec["agent"], spec["msr"], eta)
        frame = 0
        for k in range(episodes):
            (r,) = scene.rollouts(dqn, [0], [spec["agent"]], [eta], seed=seed + k, stage=k)
            frame = log_rollout(file.rec, r, frame, scene)
        return file.close()
    except BaseException:
        file.discard()
        raise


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


def rollouts_from_recording(path: str | os.PathLike, agent: str, frames: bool = False,
                            entities: dict | None = None) -> list[Episode]:
    """The episodes of `agent` in a recording, read back: one `rollouts.Episode` per training stage
    (`stage`), in order, with `env` (the scene's), `agent`, `raw_rewards` [T], `msr_rewards` [T]
    and `saltation` [T] bool as logged, `actions` [T] (None in recordings made before actions were
    logged), and the scene's `state`: `positions` [T + 1, 2] for every env (maze: int cells
    (row, col); UAV: world (x, y), with `headings` [T + 1] (radians) and `target` [2];
    LunarLander: the observation's (x, y), with `states` [T + 1, 8] (`LunarScene.STATE`)).
    LunarLander with `frames=True`: `frames` {state index: uint8 image} (decoded JPEGs).
    What a recording does not keep is None (`obs`, `success`, `terminated`, `truncated`, `eta`).
    `entities`: the file as `read_recording(path)` gave it, to read several agents with one pass.
    """
    entities = read_recording(path) if entities is None else entities
    base = f"/rollouts/{agent}"
    if f"{base}/reward/raw" not in entities:
        raise ValueError(f"{path} has no rollouts of agent {agent!r}; it has "
                         f"{sorted({e.split('/')[2] for e in entities if e.startswith('/rollouts/')})}")
    scene = scene_in(entities, base)
    if scene is None:
        raise ValueError(f"{path} has rollouts of {agent!r} but none of the scenes of {SCENE_ENVS}")
    stages, _, raw = read_series(entities[f"{base}/reward/raw"], "Scalars:scalars")
    _, _, msr = read_series(entities[f"{base}/reward/msr"], "Scalars:scalars")
    mark_stages, mark_steps, _ = read_series(entities.get(f"{base}/reward/saltation"), "Scalars:scalars")
    a_stages, _, actions = read_series(entities.get(f"{base}/action"), "Scalars:scalars")
    drawn = scene.read(entities, base, frames)
    raw, msr, actions = np.array(raw), np.array(msr), np.array(actions)
    out = []
    for stage in dict.fromkeys(stages.tolist()):
        saltation = np.zeros((stages == stage).sum(), bool)
        saltation[mark_steps[mark_stages == stage] - 1] = True
        state = dict(drawn[stage])
        out.append(Episode(env_index=0, env_seed=None, obs=None,
                           actions=actions[a_stages == stage].astype(np.int64) if len(a_stages) else None,
                           raw_rewards=raw[stages == stage], success=None, terminated=None, truncated=None,
                           state=state, frames=state.pop("frames", {}), env=scene.names[0], agent=agent,
                           stage=int(stage), msr_rewards=msr[stages == stage], saltation=saltation))
    return out


FILE_VIEWER_ESM = """
// rerun_notebook's viewer, given the file in its first state instead of a message sent later.
const RERUN_WIDGET = %s;
export default {
  async render({ model, el }) {
    const rerun = (await import(RERUN_WIDGET)).default;
    const onCustom = [];  // this view's message handlers, so the file goes to this view only
    // Left alone, the viewer opens a file at its end, following it. Ask for the first frame of the
    // shown agent's first greedy episode, paused, when the recording opens, and again every 2 s until
    // the viewer reports it (a pause, or that time): while the file is still loading, the timeline may not
    // exist yet and the request fails (rerun logs a warning); a big file takes seconds (at most 30
    // tries). A pause by the student counts as done too.
    let opened = false, done = false, asked = 0, timer = null;
    const start = model.get("_start_frame");  // the shown agent's first greedy episode (`start_frame`)
    const toStart = () => {
      asked += 1;
      const msg = { type: "time_ctrl", timeline: "frame", sequence: String(start), play: false };
      for (const handler of onCustom) handler(msg, []);
    };
    const watch = (text) => {
      let event;
      try { event = JSON.parse(text); } catch (e) { return; }
      if (event.type === "recording_open" && !opened) {
        opened = true;
        toStart();
        timer = setInterval(() => (done || asked >= 30 ? clearInterval(timer) : toStart()), 2000);
      } else if (opened && !done && (event.type === "pause" ||
                 (event.type === "time_update" && Number(event.time) === start))) {
        done = true;
        clearInterval(timer);
      }
    };
    const view = new Proxy(model, {
      get(target, name) {
        if (name === "on") return (event, handler, ...rest) => {
          if (event === "msg:custom") onCustom.push(handler);
          return target.on(event, handler, ...rest);
        };
        if (name === "send") return (msg, ...rest) => {
          if (msg === "ready") {  // this view's viewer has started: hand it the file
            const rrd = target.get("_rrd");
            const bytes = new Uint8Array(rrd.buffer, rrd.byteOffset, rrd.byteLength).slice();
            for (const handler of onCustom) handler({ type: "rrd" }, [{ buffer: bytes.buffer }]);
          } else if (typeof msg === "string" && msg.startsWith("{")) {
            watch(msg);  // the viewer's events (JSON), on their way to the kernel
          }
          return target.send(msg, ...rest);
        };
        const value = target[name];
        return typeof value === "function" ? value.bind(target) : value;
      },
    });
    return rerun.render({ model: view, el });
  },
};
"""
"""The front end of `show`'s viewer: rerun_notebook's own widget (imported from its asset server),
with two changes: when a view of it says "ready", the file's bytes (`_rrd`, part of the widget's
first state) go straight to that view, instead of a message from the kernel; and when the
recording opens, the view moves to `_start_frame` (`start_frame`: the first step of the shown
agent's first greedy episode), paused (rerun_notebook's own `time_ctrl` message)."""


def start_frame(path: str | os.PathLike) -> int:
    """The first `frame` of the agent the recording's blueprint shows (the origin of its Q(s, ·)
    view, `make_blueprint`): where its first greedy episode starts. 0 when the file has no such view
    (a recording made otherwise)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(Path(path))
    origins = [value[0][0] for entry in reader.blueprints() for chunk in reader.store(store=entry).stream().to_chunks()
               for key, value in chunk.to_record_batch().to_pydict().items()
               if key.endswith("space_origin") and value and value[0] and value[0][0].endswith("/q_values")]
    if not origins:
        return 0
    frames = [f for chunk in reader.store().stream().to_chunks() if str(chunk.entity_path).lstrip("/") == origins[0]
              for f in chunk.to_record_batch().column("frame").to_pylist()]
    return min(frames, default=0)


WASM_CACHE = Path(sys.prefix) / "share" / "msr-tutorial"
"""Where `viewer_wasm_gz` keeps the viewer's gzipped wasm: in the Python environment (the course's
.venv), so that it goes with the rerun_notebook it was made from."""

_gzip_compress = gzip.compress  # the real one, also while `_wasm_gz_from_cache` stands in for it


def viewer_wasm_gz(wasm: bytes) -> bytes:
    """`wasm`, rerun's web viewer (rerun_notebook's re_viewer_bg.wasm, 64 MB), gzip-compressed (level
    6, no time stamp), as the notebooks' asset server (`show`) and the course's site serve it.
    Compressing takes ~3 CPU-s, so the result is kept in `WASM_CACHE` under the wasm's SHA-256 and
    made once per environment; a kept file is used only when its gzip trailer (CRC-32 and length) is
    this wasm's, and one that cannot be kept (a read-only environment) is made again next time.
    Files kept for another wasm (an earlier rerun_notebook) are removed."""
    path = WASM_CACHE / f"re_viewer_bg.{hashlib.sha256(wasm).hexdigest()[:16]}.wasm.gz"
    trailer = struct.pack("<II", zlib.crc32(wasm), len(wasm) & 0xFFFFFFFF)
    try:
        kept = path.read_bytes()
        if kept[:2] == b"\x1f\x8b" and kept[-8:] == trailer:
            return kept
    except OSError:
        pass
    data = _gzip_compress(wasm, compresslevel=6, mtime=0)
    with contextlib.suppress(OSError):
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, data)
        for old in path.parent.glob("re_viewer_bg.*.wasm.gz"):
            if old != path:
                old.unlink(missing_ok=True)
    return data


@contextlib.contextmanager
def _wasm_gz_from_cache():
    """While rerun_notebook is first imported in a process: its local asset server
    (RERUN_NOTEBOOK_ASSET=serve-local) loads the viewer's wasm and gzips it at level 9 with
    `gzip.compress`, 5 CPU-s in every kernel that shows a recording. Here the wasm's compression is
    `viewer_wasm_gz`'s kept bytes (the same wasm, gzipped; the browser unpacks either alike); any
    other data is compressed as asked."""
    def compress(data, compresslevel=9, *, mtime=None):
        if len(data) > 1 << 24 and bytes(data[:4]) == b"\0asm":
            return viewer_wasm_gz(bytes(data))
        return _gzip_compress(data, compresslevel, mtime=mtime)

    before, gzip.compress = gzip.compress, compress
    try:
        yield
    finally:
        gzip.compress = before


@functools.cache
def _file_viewer_class():
    """`rerun_notebook.Viewer` with the recording's bytes in its state (see `show`), or None when
    the viewer's assets are inlined (`RERUN_NOTEBOOK_ASSET=inline`: no URL to import them from)."""
    import json

    import rerun_notebook
    import traitlets

    if not str(rerun_notebook.ESM_MOD).startswith(("http://", "https://")):
        return None

    class FileViewer(rerun_notebook.Viewer):
        _esm = FILE_VIEWER_ESM % json.dumps(str(rerun_notebook.ESM_MOD))
        _rrd = traitlets.Bytes().tag(sync=True)
        _start_frame = traitlets.Int(0).tag(sync=True)

    return FileViewer


def show(path: str | os.PathLike, width: int | str = "auto", height: int = 620):
    """Show a recording inline in a notebook with rerun's notebook viewer (offline assets).

    The viewer opens exactly the file (one recording, in the layout, the blueprint, it was saved
    with), and does so however the page and the kernel's messages race:
    - the file's bytes and the viewer's size are part of the widget's *first* state (the one the
      page creates the widget from), not changes sent after it: in a loaded JupyterLab the page
      sometimes never applied the changes and messages that followed the widget's creation, and
      the viewer came up at its minimum size on rerun's welcome page, with no file;
    - each view of the widget (JupyterLab may draw an output anew) gets the bytes from that state
      when its viewer says it is ready (`FILE_VIEWER_ESM`), with no round trip to the kernel.
    Re-logging the file through a recording stream (`log_file_from_path`) instead adds a second,
    empty recording and loses the file's blueprint in most loads. The asset server's
    announcement on first import is swallowed, so the cell shows only the viewer, and the wasm it
    serves is compressed once per environment, not in every kernel (`viewer_wasm_gz`). The viewer's
    data is not saved in the .ipynb (`make strip-notebooks`); pair it with a static picture.
    """
    from IPython.display import display

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}: see README, 'How data/ was made'")
    data = check_recording_file(path, complete=True).read_bytes()
    import_rerun()  # sets RERUN_NOTEBOOK_ASSET=serve-local unless set
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()), _wasm_gz_from_cache():
        import rerun_notebook  # its first import starts the asset server (the wasm from `viewer_wasm_gz`), announced

        FileViewer = _file_viewer_class()
    size = {"width": width, "height": height, "_width": width, "_height": height, "_url": None}
    if FileViewer is not None:
        viewer = FileViewer(**size, _rrd=data, _start_frame=start_frame(path))
    else:  # inlined assets: the plain viewer, and the file as a message when a view is ready
        viewer = rerun_notebook.Viewer(**size)

        def send_file(widget, content, buffers):
            if content == "ready":
                widget.send_rrd(data)

        viewer.on_msg(send_file)
    display(viewer)
    return viewer
