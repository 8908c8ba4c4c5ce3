"""Files of a training run besides its tables: resumable checkpoints and one model file per agent.

- `checkpoint.pt` (in a run's out_dir, every `checkpoint_every` steps, removed when the run
  completes): the whole `Trainer` state, so `train(..., resume=True)` continues exactly
  (`runs.load_checkpoint`: `read_checkpoint`, then `restore` into a fresh Trainer). Like the
  model files it holds only tensors and plain containers and is read weights-only.
- `<agent>.pt` (`save_models`, `train --save-model DIR`): one agent's Q-network as it was when it
  finished its episodes, with its config and spec; `load_model` reads it back weights-only (plain
  tensors and containers, nothing that runs code).

Both are written in a checked envelope (`ENVELOPE_FORMAT`): a weights-only torch file
`{"format": "msr_tutorial.sha256/1", "sha256": <hex>, "payload": <uint8 tensor>}` whose payload is
the torch file of the state itself and whose `sha256` is the SHA-256 of those payload bytes. The
checksum lives in the same file as what it checks, so one atomic rename writes both (a sidecar
file could be left stale by a kill between two renames); any changed byte of the payload, or of
the stored checksum, is a clear error on load instead of a silently different run. Model files of
`MODEL_FORMAT` saved before the envelope (such as those in data/models/) still load, unchecked.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import warnings
from pathlib import Path

import numpy as np
import torch

from .config import Config
from .dqn import DQN
from .records import atomic_write_bytes

__all__ = ["MODEL_FORMAT", "CHECKPOINT_FORMAT", "ENVELOPE_FORMAT", "DamagedFile", "write_checked", "read_checked",
           "save_checkpoint", "read_checkpoint", "restore", "save_models", "load_model",
           "saved_config", "check_writable"]

MODEL_FORMAT = "msr_tutorial.model/1"
CHECKPOINT_FORMAT = "msr_tutorial.checkpoint/3"
"""Version 3: plain tensors and containers only (read weights-only); 2 pickled the trainer's objects."""
ENVELOPE_FORMAT = "msr_tutorial.sha256/1"
"""The checked envelope every checkpoint and model file is written in (see the module docstring)."""

_ARRAYS = ("obs",)
"""The Trainer's numpy arrays a checkpoint keeps (as tensors)."""
_PLAIN = ("global_step", "eval_rows", "final_params")
"""The Trainer's plain values a checkpoint keeps (ints, lists, dicts of numbers and strings, tensors)."""
_LOG_ARRAYS = ("episode_count", "ep_return", "ep_len", "ep_modified", "ep_updates", "ep_loss")
_LOG_PLAIN = ("successes", "rows")
"""The same of its `EpisodeLog` (kept beside the Trainer's under "trainer", as in every version 3 file)."""
_BUFFER = ("obs", "next_obs", "action", "raw_reward", "reward", "terminated")
"""The replay buffer's arrays (its write position and size go beside them)."""


def _torch_bytes(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def write_checked(path: str | os.PathLike, state: dict) -> None:
    """Write `state` (tensors and plain containers) to `path` atomically, in the checked envelope."""
    payload = _torch_bytes(state)
    envelope = {"format": ENVELOPE_FORMAT, "sha256": hashlib.sha256(payload).hexdigest(),
                "payload": torch.frombuffer(bytearray(payload), dtype=torch.uint8)}
    atomic_write_bytes(path, _torch_bytes(envelope))


class DamagedFile(ValueError):
    """A file that cannot be read, or whose checksum does not match: its message names the file."""


def read_checked(path: str | os.PathLike, what: str, fix: str, legacy: bool = False):
    """The state in a file written by `write_checked`, read weights-only and verified.

    `what` names the file's kind and `fix` the way forward in the one-line errors (`DamagedFile`).
    `legacy`: also accept a bare (unchecked) state of an earlier version, returned as it is.
    """
    path = Path(path)
    if path.is_file() and path.stat().st_size == 0:
        raise DamagedFile(f"the {what} {path} is empty (a write cut short?); {fix}")
    if path.is_file():
        with open(path, "rb") as f:
            magic = f.read(4)
        if magic != b"PK\x03\x04" and not magic.startswith(b"\x80"):  # torch's zip, or its legacy pickle
            raise DamagedFile(f"the {what} {path} is not a file saved by torch (it does not begin like one); {fix}")
    try:
        with warnings.catch_warnings():  # torch's warnings about a damaged file: the error below says it
            warnings.simplefilter("ignore")
            outer = torch.load(path, weights_only=True)
    except Exception as e:  # truncated, random bytes, or a pickle holding more than tensors
        first = (str(e).strip().splitlines() or [""])[0].split(". ")[0][:160]  # torch's first sentence
        raise DamagedFile(f"the {what} {path} cannot be read ({type(e).__name__}{': ' + first if first else ''}); "
                          f"{fix}") from None
    if not (isinstance(outer, dict) and outer.get("format") == ENVELOPE_FORMAT):
        if legacy:
            return outer
        return None  # not ours, or an earlier version: the caller says which
    payload = outer.get("payload")
    digest = outer.get("sha256")
    if not (isinstance(payload, torch.Tensor) and payload.dtype == torch.uint8 and payload.dim() == 1
            and isinstance(digest, str)):
        raise DamagedFile(f"the {what} {path} is damaged (its envelope lacks the payload or checksum); {fix}")
    data = payload.numpy().tobytes()
    if hashlib.sha256(data).hexdigest() != digest:
        raise DamagedFile(f"the {what} {path} is damaged (its SHA-256 checksum does not match its contents); "
                          f"{fix}")
    try:
        return torch.load(io.BytesIO(data), weights_only=True)
    except Exception as e:
        raise DamagedFile(f"the {what} {path} cannot be read ({type(e).__name__}); {fix}") from None


def _tensor(a) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a))


def save_checkpoint(trainer, path: Path) -> None:
    """Write the trainer's whole state to `path` (atomically) as tensors and plain containers: the
    config rebuilds everything else (networks, env, random numbers), the rest is restored."""
    env = trainer.env.get_state()
    buffer = trainer.buffer
    state = {
        "format": CHECKPOINT_FORMAT, "config": dataclasses.asdict(trainer.config),
        "trainer": {**{k: _tensor(getattr(trainer, k)) for k in _ARRAYS}, **{k: getattr(trainer, k) for k in _PLAIN},
                    **{k: _tensor(getattr(trainer.log, k)) for k in _LOG_ARRAYS},
                    **{k: getattr(trainer.log, k) for k in _LOG_PLAIN}},
        "msr_r_prev": _tensor(trainer.msr.r_prev),
        "buffer": {**{k: _tensor(getattr(buffer, k)) for k in _BUFFER}, "pos": buffer.pos, "size": buffer.size},
        "env": {"arrays": {k: _tensor(v) for k, v in env["arrays"].items()}, "rngs": env["rngs"]},
        "dqn": trainer.dqn.state_dict(),
    }
    write_checked(path, state)


def saved_config(fields: dict, where: Path) -> dict:
    """A saved config as JSON, a field it lacks at its default; a clear error if it cannot be read."""
    unknown = sorted(set(fields) - {f.name for f in dataclasses.fields(Config)})
    if unknown:
        raise ValueError(f"{where} was written by another version of msr_tutorial: unknown config fields "
                         f"{unknown}; start afresh in another out_dir")
    try:
        return json.loads(json.dumps(dataclasses.asdict(Config(**fields))))
    except ValueError as e:
        raise ValueError(f"{where} holds a config this version rejects ({e}); start afresh in another out_dir") \
            from None


def read_checkpoint(path: Path) -> dict:
    """The state a checkpoint holds (`save_checkpoint`), verified: written by this version, with its
    config; a clear error naming the file otherwise. (`runs.load_checkpoint` restores a Trainer from it.)"""
    fix = "delete it to start the run afresh (or restore it and its run from a backup)"
    state = read_checked(path, "checkpoint", fix)
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"the checkpoint {path} was written by another version of msr_tutorial; finish the run "
                         f"with that version, or delete the checkpoint to start afresh")
    if not isinstance(state.get("config"), dict):
        raise ValueError(f"the checkpoint {path} is damaged (it holds no config); {fix}")
    return state


def restore(trainer, state: dict, path: Path):
    """`trainer` (a fresh `train.Trainer` of the checkpoint's config) with a checkpoint's `state`
    restored into it; returns it. A state that does not fit is a clear error naming `path`."""
    try:
        for k in _ARRAYS:
            setattr(trainer, k, state["trainer"][k].numpy())
        for k in _PLAIN:
            setattr(trainer, k, state["trainer"][k])
        for k in _LOG_ARRAYS:
            setattr(trainer.log, k, state["trainer"][k].numpy())
        for k in _LOG_PLAIN:
            setattr(trainer.log, k, state["trainer"][k])
        trainer.msr.r_prev = state["msr_r_prev"].numpy()
        for k in _BUFFER:
            getattr(trainer.buffer, k)[...] = state["buffer"][k].numpy()
        trainer.buffer.pos, trainer.buffer.size = state["buffer"]["pos"], state["buffer"]["size"]
        trainer.env.set_state({"arrays": {k: v.numpy() for k, v in state["env"]["arrays"].items()},
                               "rngs": state["env"]["rngs"]})
        trainer.dqn.load_state_dict(state["dqn"])
    except (KeyError, TypeError, AttributeError, RuntimeError, IndexError, ValueError) as e:
        raise ValueError(f"the checkpoint {path} does not hold a whole trainer ({type(e).__name__}: {e}); delete it "
                         f"to start the run afresh (or restore it and its run from a backup)") from None
    trainer.resumed_episodes = int(trainer.episode_count.min())
    return trainer


def save_models(trainer, directory: str | os.PathLike) -> list[Path]:
    """Save each agent's Q-network (as it was when it finished its episodes) to DIR/<agent>.pt.

    A file holds the run's config, the agent's spec and its weights: a few hundred KB at most.
    """
    directory = Path(directory)
    check_writable(directory, "model_dir (--save-model)")
    paths = []
    for i, spec in enumerate(trainer.specs):
        params = trainer.final_params.get(i) or trainer.dqn.q_network.agent_params(i)
        model = {"format": MODEL_FORMAT, "config": dataclasses.asdict(trainer.config), "agent": spec,
                 "obs_dim": trainer.obs_dim, "n_actions": trainer.n_actions,
                 "episodes": int(trainer.episode_count[i]), "params": params}
        paths.append(directory / f"{spec['agent']}.pt")
        write_checked(paths[-1], model)
    return paths


def load_model(path: str | os.PathLike):
    """Load a model saved by `save_models`: returns (DQN with one agent, agent spec, Config)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}: train with --save-model to make one")
    fix = "it is not a model saved by msr_tutorial, or a damaged one: save it again (train --save-model)"
    state = read_checked(path, "model file", fix, legacy=True)
    if not isinstance(state, dict) or state.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path} is not a model saved by msr_tutorial (format {MODEL_FORMAT})")
    try:
        return _model(state)
    except (KeyError, TypeError, AttributeError, RuntimeError, IndexError, ValueError) as e:
        raise ValueError(f"the model file {path} does not hold a whole model ({type(e).__name__}: {e}); {fix}") \
            from None


def _model(state: dict):
    config = Config(**state["config"])
    spec = state["agent"]
    dqn = DQN.from_config(config, [spec["seed"]], state["obs_dim"], state["n_actions"])
    dqn.q_network.set_agent_params(0, state["params"])
    dqn.sync_target()
    return dqn, spec, config


def check_writable(out: Path, what: str = "out_dir (--out)", create: bool = True) -> None:
    """Make `out` if needed (with `create`); a clear error naming it as `what` if it cannot be a
    folder (a file, a symbolic link that leads nowhere) or files cannot be written there."""
    out = Path(out)
    if out.is_symlink() and not out.exists():
        raise ValueError(f"{what} {str(out)!r} is a symbolic link that leads to no folder (a loop, or its target is "
                         f"missing); give another folder")
    if out.exists() and not out.is_dir():
        raise ValueError(f"{what} {str(out)!r} is a file, not a folder; give another folder")
    if not create:
        return
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ValueError(f"{what} {str(out)!r} is not a writable folder: {e.strerror or e}; give another folder") \
            from None
