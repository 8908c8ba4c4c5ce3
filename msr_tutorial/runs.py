"""A run folder: what `train(config, out_dir)` writes and how it is trusted, resumed and merged.

A run folder holds:
- `config.json`: the config, the command that made the run, the kernels it computed with, and
  `complete`; a completed run's SHA-256 digests of its tables (`digests`, `check_digests`), so that
  an edited table is refused rather than trusted (`accept_run` adds them for tables made without);
- `records.csv(.gz)`, one row per agent per episode, and `evals.csv.gz` (greedy evaluations during
  training), written at every checkpoint and at the end;
- `checkpoint.pt` while the run is unfinished (`checkpoints.save_checkpoint`), so that `train(...,
  resume=True)` continues exactly (`load_checkpoint`); removed when it completes.

`train` decides what a call does with a folder (start, resume, return a completed run's verified
table, retrain a completed run only to save its missing models), under the folder's lock (one
writer per folder, `locks.exclusive`). `merge_chunks` assembles one study part from runs of chunks
of its seeds, byte for byte the part run whole. The training loop itself is `train.Trainer`.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from .checkpoints import (
    check_writable,
    load_model,
    read_checked,
    read_checkpoint,
    restore,
    save_checkpoint,
    save_models,
    saved_config,
    write_checked,
)
from .config import Config
from .evaluate import read_eval, read_evals, write_eval, write_evals
from .kernels import describe, in_force, same_results
from .locks import exclusive
from .records import atomic_write_bytes, read_records, remove_temporaries, write_records
from .split import SplitTrainer
from .train import Diverged, Trainer, format_size

__all__ = ["train", "load_checkpoint", "check_disk", "table_names", "resumed_kernels", "digests", "DIGEST_TABLES",
           "check_digests", "accept_run", "read_run_config", "IGNORED_ON_RESUME", "check_same_config",
           "completed_table", "completed_evals", "models_saved", "merge_chunks"]


def train(config: Config, out_dir: str | os.PathLike | None = None, resume: bool = False,
          callbacks=(), progress: bool = True, command: str | None = None,
          model_dir: str | os.PathLike | None = None, records_file: str = "records.csv", jobs: int | None = 1):
    """Train the config's agents in one batch; return the record table (a DataFrame).

    `jobs` > 1 (None: every core) splits the seeds over that many processes (`split.SplitTrainer`):
    the same table, sooner on a machine with idle cores; for a quick look without `out_dir` or
    `model_dir` (a study's parts run side by side with `study --jobs`).

    With `out_dir`: writes `config.json` (with `command`, the line that made it, if given),
    `records.csv` (and with `config.eval_every`, `evals.csv.gz`) at every checkpoint and at the
    end, and `checkpoint.pt` every
    `config.checkpoint_every` global steps (removed when the run completes). `records_file`
    names the table (`records.csv.gz` for a compressed one). `resume=True`
    continues from `checkpoint.pt` if there is one; a finished run is not retrained.
    With `model_dir`, each agent's final Q-network is saved there (`save_models`).

    One process at a time writes a run folder: it is locked (`locks.exclusive`) for the whole
    call, and a second writer is refused with the first one's pid. A run whose TD loss turns NaN
    or inf stops with `Diverged` and stays incomplete.
    """
    _check_arguments(config, out_dir, resume, model_dir)
    now = in_force()  # the kernels this run computes with (a clear error for an unknown MSR_KERNELS)
    if jobs != 1:
        if out_dir is not None or model_dir is not None:
            raise ValueError("jobs > 1 trains without a run folder: leave out out_dir and model_dir, or use jobs=1 "
                             "(a study's parts side by side: python -m msr_tutorial study NAME --jobs N)")
        return SplitTrainer(config, jobs).run(callbacks, progress)
    if out_dir is None:
        trainer = Trainer(config)
        table = trainer.run(callbacks, progress)
        if model_dir is not None:
            save_models(trainer, model_dir)
        return table
    out = Path(out_dir)
    check_writable(out, create=False)  # a path that cannot be a folder (a symlink loop, a file) says so first
    with exclusive(out, "the run folder (out_dir, --out)"):
        return _train_in(out, config, resume, callbacks, progress, command, model_dir, records_file, now)


def _check_arguments(config, out_dir, resume, model_dir) -> None:
    """One clear line for arguments of the wrong kind (from Python; the command line makes them right)."""
    if not isinstance(config, Config):
        example = f"Config(**{config!r})" if isinstance(config, dict) else "Config.for_env('maze', seeds=(0, 1))"
        raise ValueError(f"config must be a Config, e.g. {example[:80]}, got a {type(config).__name__}")
    for name, value in (("out_dir", out_dir), ("model_dir", model_dir)):
        if value is not None and not isinstance(value, (str, os.PathLike)):
            raise ValueError(f"{name} must be a folder's path (a str or os.PathLike), got {value!r}")
        if value is not None and not str(value).strip():
            raise ValueError(f"{name} must name a folder, got an empty path (use '.' for the current folder)")
    if resume and out_dir is None:
        raise ValueError("resume=True continues the run saved in out_dir: give out_dir (the run's folder), or "
                         "leave resume out")


def _train_in(out: Path, config: Config, resume: bool, callbacks, progress: bool, command, model_dir, records_file,
              now: dict):
    """`train` into `out`, whose lock the caller holds."""
    ckpt, records_path, config_path = out / "checkpoint.pt", out / records_file, out / "config.json"
    meta = {"config": dataclasses.asdict(config), "command": command, "kernels": [now]}
    if config_path.exists():
        old = read_run_config(config_path)
        meta["command"] = old.get("command") or command
        meta["kernels"] = resumed_kernels(old.get("kernels"), meta["kernels"][0])
        if not resume:
            raise ValueError(f"out_dir {str(out)!r} already holds a run; pass resume=True (--resume) "
                             f"to continue it, or choose another out_dir")
        check_same_config(old["config"], config, config_path)
        if old.get("diverged"):
            raise ValueError(f"{out} holds a run that diverged ({old['diverged'].split('. ')[0]}); resumed, it would "
                             f"again (runs are deterministic): train with other values in another out_dir")
        if old["complete"] and records_path.exists():
            table = completed_table(records_path, config)
            if config.eval_every:
                completed_evals(out / "evals.csv.gz")
            check_digests(out, old, table_names(config, records_path.name))  # is it the table the run wrote?
            if model_dir is None or models_saved(config, model_dir):
                return table  # nothing to write (also on read-only media)
            # the models of a completed run are missing (a full disk, or --save-model added): the
            # run is deterministic, so it is retrained (from its checkpoint if one is left) to save them,
            # where the kernels are the run's own (elsewhere the retrained tables would differ)
            made_with = (old.get("kernels") or [None])[-1]
            if made_with is not None and not same_results(made_with, now):
                raise ValueError(f"the models of the completed run in {out} are missing, and this machine's "
                                 f"kernels ({describe(now)}) are not the run's ({describe(made_with)}): retrained "
                                 f"here its tables would change; save the models where the run was made, or "
                                 f"train afresh in another out_dir")
    check_writable(out)
    if model_dir is not None:
        check_writable(Path(model_dir), "model_dir (--save-model)")
        remove_temporaries(model_dir, [f"{s['agent']}.pt" for s in config.agents()])
    remove_temporaries(out, [ckpt.name, records_path.name, config_path.name, "evals.csv.gz"])
    check_disk(config, out, records_file)
    trainer = load_checkpoint(ckpt, config) if resume and ckpt.exists() else Trainer(config)
    atomic_write_bytes(config_path, json.dumps({**meta, "complete": False}, indent=2).encode())

    def write_tables(t: Trainer, table):
        write_records(records_path, table)
        if config.eval_every:
            write_evals(out / "evals.csv.gz", t.evals())

    def checkpoint(t: Trainer):
        # The tables first: if the disk fills, the last complete checkpoint is left as it was.
        write_tables(t, t.table())
        save_checkpoint(t, ckpt)

    try:
        table = trainer.run(callbacks, progress, checkpoint)
    except Diverged as e:  # said in config.json, so that a --resume refuses at once (it would diverge again)
        atomic_write_bytes(config_path, json.dumps({**meta, "complete": False, "diverged": str(e)},
                                                   indent=2).encode())
        raise
    # The results first (records, evaluations, then config.json saying they are complete), then
    # what is optional (the models): a full disk while saving the models loses no result.
    write_tables(trainer, table)
    atomic_write_bytes(config_path, json.dumps({**meta, "complete": True,
                                                "sha256": digests(out, table_names(config, records_path.name))},
                                               indent=2).encode())
    if model_dir is not None:
        save_models(trainer, model_dir)
    ckpt.unlink(missing_ok=True)
    return table


def load_checkpoint(path: Path, config: Config) -> Trainer:
    """The `Trainer` saved at `path` (`checkpoints.save_checkpoint`), which must have been made with
    `config`: the resume of a run."""
    state = read_checkpoint(path)
    check_same_config(state["config"], config, path)
    return restore(Trainer(config), state, path)


ROW_DISK = {".csv": 128, ".gz": 32}
"""Bytes one row takes in records.csv (measured: 106) and in records.csv.gz (24), rounded up."""


def check_disk(config: Config, folder: Path, records_file: str) -> None:
    """A clear error up front when the record table (`ROW_DISK` a row, twice: the next copy is
    written before the last is replaced) cannot fit on the disk of `folder`."""
    import shutil

    need = 2 * len(config.agents()) * config.episodes * ROW_DISK[Path(records_file).suffix]
    free = shutil.disk_usage(folder).free
    if need > free:
        raise ValueError(f"the record table of {len(config.agents())} agents x {config.episodes:,} episodes needs "
                         f"about {format_size(need)} on disk, more than the {format_size(free)} free for out_dir "
                         f"{str(folder)!r}: "
                         f"use fewer episodes or seeds, or free space (or choose another out_dir)")


def table_names(config: Config, records_name: str) -> list[str]:
    """The tables a completed run's digests cover: its records, and its evaluations if it has them."""
    return [records_name] + (["evals.csv.gz"] if config.eval_every else [])


def resumed_kernels(saved, now: dict) -> list:
    """A run's `kernels` record after a resume: the kernels of every sitting that computed with
    others than the one before (one entry: the whole run computed with the same kernels). Runs
    made before the record start theirs with None (not known)."""
    kept = list(saved) if isinstance(saved, list) and saved else [None]
    return kept if same_results(kept[-1], now) else [*kept, now]


def digests(folder: Path, names) -> dict:
    """{name: SHA-256 hex digest} of the files `names` in `folder` (a completed run's config.json
    holds those of its tables, so that a changed value is found even where it is in range)."""
    import hashlib

    return {name: hashlib.sha256((Path(folder) / name).read_bytes()).hexdigest() for name in names}


DIGEST_TABLES = ("records.csv", "records.csv.gz", "evals.csv.gz")
"""The tables a completed run's digests must cover, where the run has them."""


def check_digests(folder: Path, saved: dict, names=None) -> None:
    """A clear error unless the completed run in `folder` (its config.json: `saved`) has well-formed
    SHA-256 digests of its tables `names` (None: those of `DIGEST_TABLES` in the folder) and each
    table still has its digest. A run whose digests are missing or malformed (config.json edited,
    or made by a version before digests were kept) is refused too: `accept_run` (the `accept`
    command) adds them for tables their owner vouches for."""
    import re

    folder = Path(folder)
    names = [n for n in DIGEST_TABLES if (folder / n).is_file()] if names is None else list(names)
    sha = saved.get("sha256")
    well_formed = isinstance(sha, dict) and all(isinstance(v, str) and re.fullmatch("[0-9a-f]{64}", v)
                                                for v in sha.values())
    if not well_formed or any(n not in sha for n in names):
        what = "no digests" if not sha else ("malformed digests" if not well_formed else
                                             f"no digest of {[n for n in names if n not in sha][0]}")
        raise ValueError(f"{folder / 'config.json'} marks its run complete but holds {what} of its tables "
                         f"('sha256'): it was edited, or made before digests were kept. If the tables are as the run "
                         f"wrote them, accept them explicitly: python -m msr_tutorial accept {folder}; else delete "
                         f"the folder and train afresh")
    for name, digest in sha.items():
        path = folder / name
        if path.is_file() and digests(folder, [name])[name] != digest:
            raise ValueError(f"{path} was changed after its run completed (its SHA-256 differs from the one in "
                             f"config.json); delete it and rerun the same command with --resume to remake it")


def accept_run(folder: str | os.PathLike) -> dict:
    """Add the SHA-256 digests of its tables to a completed run made before digests were kept (or
    whose config.json lost them), so that it can be resumed, merged and checked like a new one;
    returns them. The tables must read back whole and be that run's (every agent, episodes 1..N);
    whether a value in them was changed by hand cannot be told: that is what the caller vouches
    for. config.json records that the digests were accepted, when and by which command."""
    import datetime

    folder = Path(folder)
    path = folder / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"no run in {folder}: it has no config.json")
    with exclusive(folder, "the run folder"):
        saved = read_run_config(path)
        if not saved["complete"]:
            raise ValueError(f"{folder} holds an unfinished run: finish it (rerun its command with --resume); "
                             f"its digests are written when it completes")
        config = Config(**saved["config"])
        records = next((n for n in ("records.csv.gz", "records.csv") if (folder / n).is_file()), None)
        if records is None:
            raise FileNotFoundError(f"{folder} has no records.csv(.gz): there is no table to accept")
        names = table_names(config, records)
        try:
            check_digests(folder, saved, names)
        except ValueError as e:
            if "was changed after" in str(e):
                raise
        else:
            raise ValueError(f"{folder} has its digests already, and its tables match them: nothing to accept")
        completed_table(folder / records, config)
        if config.eval_every:
            completed_evals(folder / "evals.csv.gz")
        sha = digests(folder, names)
        when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d")
        note = (f"added on {when} by `python -m msr_tutorial accept` (runs.accept_run), after the run completed "
                f"without them: whoever ran it vouched for the tables; that they are the run's own was not checked")
        atomic_write_bytes(path, json.dumps({**saved, "sha256": sha, "sha256_accepted": note}, indent=2).encode())
    from . import manifest

    where = manifest.locate(path)
    if where is not None and (where[0] / manifest.NAME).is_file():  # committed data: its manifest entry too
        manifest.update([path])
    return sha


def read_run_config(path: Path) -> dict:
    """A run's config.json as a dict with `config` (a dict), `command` and `complete` (a bool); one
    clear line naming the file when it is not one (empty, truncated, `{}`, `[]`, a wrong type)."""
    fix = "restore it, or start afresh in another out_dir (or delete the folder)"
    try:
        old = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise ValueError(f"{path} is not a readable run config ({e}); {fix}") from None
    if not (isinstance(old, dict) and isinstance(old.get("config"), dict)):
        raise ValueError(f"{path} is not a run config (a JSON object with a 'config' object); {fix}")
    if not isinstance(old.get("complete", False), bool) or not isinstance(old.get("command") or "", str):
        raise ValueError(f"{path} is not a run config: 'complete' must be true or false and 'command' a string; "
                         f"{fix}")
    return {**old, "complete": old.get("complete", False)}


IGNORED_ON_RESUME = ("threads", "checkpoint_every")
"""Config fields a run may resume with another value of: they do not change its results."""


def check_same_config(saved: dict, config: Config, where: Path) -> None:
    """A clear error, naming the fields that differ, unless `saved` (a config.json's or a
    checkpoint's config) is `config` up to `IGNORED_ON_RESUME`."""
    old, new = saved_config(saved, where), saved_config(dataclasses.asdict(config), where)
    differ = [k for k in new if k not in IGNORED_ON_RESUME and old.get(k) != new[k]]
    if differ:
        detail = ", ".join(f"{k}: saved {old.get(k)!r}, given {new[k]!r}" for k in differ)
        raise ValueError(f"{where} holds a run with another config ({detail}); resume with the same arguments, "
                         f"or choose another out_dir")


def completed_table(path: Path, config: Config):
    """The record table of a completed run, verified before it is trusted: every agent of the
    config with episodes 1..N, in order (a table cut short, or of another run, is an error)."""
    fix = "delete it and rerun the same command with --resume to remake it"
    try:
        table = read_records(path)
    except ValueError as e:
        raise ValueError(f"{e}; {fix}") from None
    agents, n = [s["agent"] for s in config.agents()], config.episodes
    expected_agent = np.repeat(agents, n)
    expected_episode = np.tile(np.arange(1, n + 1), len(agents))
    if len(table) != len(expected_agent):
        raise ValueError(f"{path} holds {len(table)} rows, but the completed run has {len(agents)} agents x {n} "
                         f"episodes = {len(expected_agent)}; {fix}")
    if not (np.array_equal(table["agent"].to_numpy(dtype=str), expected_agent)
            and np.array_equal(table["episode"].to_numpy(), expected_episode)):
        raise ValueError(f"{path} does not hold the completed run's agents {agents} with episodes 1-{n} in order; "
                         f"{fix}")
    bad = np.flatnonzero(table["steps"].to_numpy() < 1)
    if bad.size:
        raise ValueError(f"{path}: data row {bad[0] + 1} has steps {table['steps'].iloc[bad[0]]} (an episode has at "
                         f"least one step); {fix}")
    return table


def completed_evals(path: Path) -> None:
    """A completed run's evaluations during training must read back (a clear error if not)."""
    try:
        read_evals(path)
    except (ValueError, FileNotFoundError) as e:
        raise ValueError(f"{e}; delete the run's records.csv and rerun the same command with --resume to remake "
                         f"both") from None


def models_saved(config: Config, model_dir) -> bool:
    """Whether every agent's model file is in `model_dir` (False if one is missing: the caller
    saves them); each one there is loaded and must be that agent's model of this config, else a
    clear error naming it (a damaged file, or another run's)."""
    fix = "delete it and rerun the same command with --resume to save it again"
    complete = True
    for spec in config.agents():
        path = Path(model_dir) / f"{spec['agent']}.pt"
        if not path.is_file():
            complete = False
            continue
        try:
            _, saved_spec, saved_config = load_model(path)
            check_same_config(dataclasses.asdict(saved_config), config, path)
        except ValueError as e:
            raise ValueError(f"{str(e).split('; ')[0]}; {fix}") from None
        if saved_spec.get("agent") != spec["agent"] or saved_spec.get("seed") != spec["seed"]:
            raise ValueError(f"{path} holds the model of agent {saved_spec.get('agent')!r}, not "
                             f"{spec['agent']!r}; {fix}")
    return complete


def merge_chunks(chunks, out_dir: str | os.PathLike, config: Config, command: str | None = None) -> Path:
    """Assemble one study part from finished runs of chunks of its seeds (each made by the same
    part with `seeds` set to a subset, e.g. `study lunar --parts dqn --seeds 0-4 --out A`).

    An agent's run depends only on its seed, so the chunks' agents are the part's agents: this
    writes into `out_dir` the files the part run in one batch writes (records.csv.gz, evals.csv.gz
    when the part evaluates, greedy_eval.csv.gz when every chunk has one, models/, config.json with
    `command`), rows in the part's agent order. Each chunk must be complete, of `config` up to its
    seeds, and together they must hold every seed of `config` once. Returns `out_dir`.
    """
    chunks, out = [Path(c) for c in chunks], Path(out_dir)
    with exclusive(out, "the part's folder"):
        return _merge(chunks, out, config, command)


def _merge(chunks: list[Path], out: Path, config: Config, command) -> Path:
    """`merge_chunks` into `out`, whose lock the caller holds."""
    import pandas as pd

    seen: list[int] = []
    made_from = []  # the chunks' commands
    kernels: list = []  # every sitting's kernels, of every chunk
    for c in chunks:
        saved = read_run_config(c / "config.json")
        made_from.append(saved["command"])
        if not saved["complete"]:
            raise ValueError(f"{c} holds an unfinished run: finish it (rerun its command) before merging")
        check_digests(c, saved, table_names(config, "records.csv.gz"))
        for k in saved.get("kernels") or [None]:
            if kernels and not same_results(kernels[0], k):
                if len(kernels) == 1 and c == chunks[0]:
                    raise ValueError(f"{c} was resumed on other kernels than it started with, so it is not the "
                                     f"chunk run in one sitting; rerun it on one kind of CPU, or with "
                                     f"MSR_KERNELS=compatible (README, 'Reproducibility')")
                raise ValueError(f"{c} was computed with other kernels than {chunks[0]} "
                                 f"({describe(k) if k else 'not recorded'}; the first: "
                                 f"{describe(kernels[0]) if kernels[0] else 'not recorded'}), so the merged part "
                                 f"would not be the part run whole; rerun the chunks on one kind of CPU, or all "
                                 f"with MSR_KERNELS=compatible (README, 'Reproducibility')")
            kernels.append(k)
        seeds = tuple(saved["config"].get("seeds", ()))
        try:
            check_same_config(saved["config"], dataclasses.replace(config, seeds=seeds), c / "config.json")
        except ValueError as e:
            raise ValueError(f"{str(e).split('; ')[0]}: it is not a chunk of this part; remake it with the part's "
                             f"arguments and --seeds, or leave it out") from None
        seen += seeds
    if sorted(seen) != sorted(config.seeds):
        raise ValueError(f"the chunks hold seeds {sorted(seen)}, the part needs {sorted(config.seeds)} once each; "
                         f"run the missing chunk or leave out the extra one")
    order = {s["agent"]: k for k, s in enumerate(config.agents())}

    def merged(read, name: str, key: str):
        table = pd.concat([read(c / name) for c in chunks], ignore_index=True)
        return table.iloc[np.lexsort((table[key].to_numpy(), table["agent"].map(order).to_numpy()))]

    out.mkdir(parents=True, exist_ok=True)
    records = merged(read_records, "records.csv.gz", "episode").reset_index(drop=True)
    write_records(out / "records.csv.gz", records)
    completed_table(out / "records.csv.gz", config)  # every agent, episodes 1..N, in order
    if config.eval_every:
        write_evals(out / "evals.csv.gz", merged(read_evals, "evals.csv.gz", "global_step"))
    if all((c / "greedy_eval.csv.gz").is_file() for c in chunks):
        write_eval(out / "greedy_eval.csv.gz", merged(read_eval, "greedy_eval.csv.gz", "eval_episode"))
    fix = "rerun that chunk's command with --resume to save it again"
    (out / "models").mkdir(exist_ok=True)
    for c in chunks:
        for path in sorted((c / "models").glob("*.pt")):
            state = read_checked(path, "model file", fix)
            state["config"] = dataclasses.asdict(config)  # the part's config: the agent is the same
            write_checked(out / "models" / path.name, state)
    tables = ["records.csv.gz"] + (["evals.csv.gz"] if config.eval_every else [])
    meta = {"config": dataclasses.asdict(config), "command": command, "complete": True,
            "sha256": digests(out, tables), "chunks": made_from, "kernels": kernels[:1]}
    atomic_write_bytes(out / "config.json", json.dumps(meta, indent=2).encode())
    return out
