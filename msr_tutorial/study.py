"""Multi-batch studies: the paper's experiments as named lists of training runs.

`python -m msr_tutorial study uav` runs Table 1's settings (DQN, Double DQN, Dueling DQN, each
without and with MSR at η = 2, 10 seeds, 5000 episodes): one batch per algorithm, since the
algorithm is one per batch. Each part is its own resumable run in OUT/<part>/ (records,
config with the exact command, checkpoints); a finished part is not retrained, so the study
can be run part by part (`--parts dqn`) and resumed after an interrupt.
"""

from __future__ import annotations

import os
from pathlib import Path

from .dqn import ALGOS
from .train import Config, train

__all__ = ["STUDIES", "study_parts", "run_study"]


def _uav(algo: str) -> Config:
    return Config.for_env("uav", algo=algo, seeds=tuple(range(10)), msr=True, eta=(2.0,), baseline=True)


STUDIES = {"uav": {algo: (lambda a=algo: _uav(a)) for algo in ALGOS}}
"""{study: {part: () -> Config}}."""


def study_parts(name: str) -> dict:
    if name not in STUDIES:
        raise ValueError(f"study must be one of {sorted(STUDIES)}, got {name!r}")
    return {part: make() for part, make in STUDIES[name].items()}


def run_study(name: str, out: str | os.PathLike, parts=None, progress: bool = True, command: str | None = None):
    """Run (or resume) the parts of a study into OUT/<part>/; returns {part: record table}."""
    all_parts = study_parts(name)
    parts = list(all_parts) if not parts else list(parts)
    unknown = [p for p in parts if p not in all_parts]
    if unknown:
        raise ValueError(f"parts must be among {list(all_parts)}, got {unknown}")
    tables = {}
    for part in parts:
        out_dir = Path(out) / part
        tables[part] = train(all_parts[part], out_dir, resume=True, progress=progress, command=command,
                             model_dir=out_dir / "models", records_file="records.csv.gz")
    return tables

