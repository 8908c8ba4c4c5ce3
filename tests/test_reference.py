"""The trainer reproduces reference record tables exactly (guards speed work against changing learning).

The tables in tests/data were made by the trainer as it was before its hand-written backward
and flat Adam (autograd + torch.optim.Adam, commit "Review fixes: dueling head ..."), with the
configs below. The optimized trainer reproduces them bit for bit. To rewrite them after an
intended change of learning (and say so in the commit):
    python tests/test_reference.py
"""

from pathlib import Path

import numpy as np
import pytest

from msr_tutorial import Config, read_records, train, write_records
from msr_tutorial.records import COLUMNS

DATA = Path(__file__).parent / "data"


def reference_config(algo: str) -> Config:
    return Config(algo=algo, seeds=(0, 1), msr=True, baseline=True, episodes=60, learning_starts=100,
                  buffer_size=2000, eps_decay_steps=500, hidden=(16,),
                  max_grad_norm=10.0 if algo == "double" else None, loss="huber" if algo == "dueling" else "mse")


@pytest.mark.parametrize("algo", ["dqn", "double", "dueling"])
def test_trainer_reproduces_reference_table(algo):
    expected = read_records(DATA / f"reference_{algo}.csv.gz")
    table = train(reference_config(algo), progress=False)
    for col in COLUMNS:
        np.testing.assert_array_equal(table[col], expected[col], err_msg=col)


if __name__ == "__main__":
    for algo in ("dqn", "double", "dueling"):
        write_records(DATA / f"reference_{algo}.csv.gz", train(reference_config(algo), progress=False))
