"""The trainer reproduces reference record tables exactly: a guard for speed work.

`reference_<algo>.csv.gz` were made by the trainer before the speed work (autograd and a
per-layer `torch.optim.Adam(foreach=True)`, commit "Review fixes: dueling head ..."). With
`fused_adam=False` today's trainer (hand-written backward, flat parameters, cached draws)
reproduces them bit for bit. `reference_fused_<algo>.csv.gz` pin the default (fused Adam,
whose rounding differs in the last bit) against unintended changes. After an intended change
of learning, rewrite the fused ones and say so in the commit:
    python tests/test_reference.py
"""

from pathlib import Path

import numpy as np
import pytest

from msr_tutorial import Config, read_records, train, write_records
from msr_tutorial.records import COLUMNS

DATA = Path(__file__).parent / "data"
ALGOS = ("dqn", "double", "dueling")


def reference_config(algo: str, fused_adam: bool) -> Config:
    return Config(algo=algo, seeds=(0, 1), msr=True, baseline=True, episodes=60, learning_starts=100,
                  buffer_size=2000, eps_decay_steps=500, hidden=(16,), fused_adam=fused_adam,
                  max_grad_norm=10.0 if algo == "double" else None, loss="huber" if algo == "dueling" else "mse")


@pytest.mark.parametrize("fused", [False, True], ids=["before-speed-work", "fused"])
@pytest.mark.parametrize("algo", ALGOS)
def test_trainer_reproduces_reference_table(algo, fused):
    expected = read_records(DATA / f"reference{'_fused' if fused else ''}_{algo}.csv.gz")
    table = train(reference_config(algo, fused), progress=False)
    for col in COLUMNS:
        np.testing.assert_array_equal(table[col], expected[col], err_msg=col)


if __name__ == "__main__":
    for algo in ALGOS:
        write_records(DATA / f"reference_fused_{algo}.csv.gz", train(reference_config(algo, True), progress=False))
