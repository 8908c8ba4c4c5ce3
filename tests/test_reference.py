"""The trainer reproduces reference record tables exactly: a guard for speed work and refactors.

- `reference_<algo>.csv.gz` were made by the trainer before the speed work (autograd and a
  per-layer `torch.optim.Adam(foreach=True)`). With `fused_adam=False`, today's fast update
  (hand-written backward, flat parameters, cached draws) reproduces them bit for bit, and so does
  `update="autograd"` (`DQN.loss` + `loss.sum().backward()` + `torch.optim.Adam`), fused or not.
- `reference_fused_<algo>.csv.gz` pin the default (fused Adam, whose rounding differs in the last
  bit) against unintended changes.
- `v1_<name>.csv.gz` were made at commit 0fb18bd (before the restructuring into config.py,
  checkpoints.py, rollouts.py, Gymnasium vector envs and pandas tables, when MSR ran inside the
  replay buffer) on the maze (`V1_CONFIGS`); today's trainer reproduces them bit for bit. Its UAV
  tables were retired when eq. 14's target term was added to the env, its LunarLander table when
  every LunarLander episode got an explicit reset seed (`envs.replayable`).
- `v2_<name>.csv.gz` (`V2_CONFIGS`) were made by the autograd update: the UAV ones when eq. 14 got
  its target term and Dueling DQN its two streams (the commit after 0dd7393), the LunarLander
  one when its episodes got explicit reset seeds.
- `reference_dueling.csv.gz` and `reference_fused_dueling.csv.gz` were remade then too, by the
  autograd update (the single-layer dueling head before it has no successor to compare with).
After an intended change of learning, rewrite the fused ones and say so in the commit:
    python tests/test_reference.py
"""

from pathlib import Path

import numpy as np
import pytest

from msr_tutorial import Config, read_records, train, write_records
from msr_tutorial.records import COLUMNS

DATA = Path(__file__).parent / "data"
ALGOS = ("dqn", "double", "dueling")


def reference_config(algo: str, fused_adam: bool, update: str = "fast") -> Config:
    return Config(algo=algo, seeds=(0, 1), msr=True, baseline=True, episodes=60, learning_starts=100,
                  buffer_size=2000, eps_decay_steps=500, hidden=(16,), fused_adam=fused_adam, update=update,
                  max_grad_norm=10.0 if algo == "double" else None, loss="huber" if algo == "dueling" else "mse")


def _uav(algo: str, **kw) -> Config:
    return Config.for_env("uav", algo=algo, seeds=(0, 1), episodes=40, learning_starts=200, eps_decay_steps=1500,
                          hidden=(16, 16), buffer_size=3000, **kw)


V2_CONFIGS = {
    **{f"uav_{a}": (lambda a=a: _uav(a, msr=True, eta=(2.0,), baseline=True)) for a in ALGOS},
    "uav_terminal": lambda: _uav("dqn", terminal_scale=1.55),
    "lunar_dqn": lambda: Config.for_env("lunar", seeds=(0, 1), msr=True, eta=(5.0, 1.0), baseline=True, episodes=6,
                                        learning_starts=200, eps_decay_steps=600, hidden=(16,), buffer_size=3000),
}
"""The short runs that made `v2_<name>.csv.gz`."""

V1_CONFIGS = {
    "maze_autograd_ref": lambda: Config(algo="dqn", seeds=(0, 1, 2), msr=True, eta=(2.0, 0.5), baseline=True,
                                        episodes=50, learning_starts=100, buffer_size=2000, eps_decay_steps=500,
                                        hidden=(16,), fused_adam=False),
}
"""The short runs that made `v1_<name>.csv.gz` at commit 0fb18bd."""


def assert_same_table(table, expected):
    assert list(table.columns) == list(COLUMNS)
    for col in COLUMNS:
        np.testing.assert_array_equal(table[col].to_numpy(), expected[col].to_numpy(), err_msg=col)


@pytest.mark.parametrize("fused", [False, True], ids=["before-speed-work", "fused"])
@pytest.mark.parametrize("algo", ALGOS)
def test_trainer_reproduces_reference_table(algo, fused):
    expected = read_records(DATA / f"reference{'_fused' if fused else ''}_{algo}.csv.gz")
    assert_same_table(train(reference_config(algo, fused), progress=False), expected)


@pytest.mark.parametrize("fused", [False, True], ids=["foreach", "fused"])
@pytest.mark.parametrize("algo", ALGOS)
def test_autograd_update_equals_fast_update(algo, fused):
    """The readable update (autograd, torch.optim.Adam) and the fast one give the same table."""
    expected = read_records(DATA / f"reference{'_fused' if fused else ''}_{algo}.csv.gz")
    assert_same_table(train(reference_config(algo, fused, update="autograd"), progress=False), expected)


def test_autograd_update_on_the_maze_with_msr():
    config = V1_CONFIGS["maze_autograd_ref"]()
    expected = read_records(DATA / "v1_maze_autograd_ref.csv.gz")
    assert_same_table(train(Config(**{**config.__dict__, "update": "autograd"}), progress=False), expected)


@pytest.mark.parametrize("name", list(V1_CONFIGS))
def test_trainer_reproduces_version_1(name):
    assert_same_table(train(V1_CONFIGS[name](), progress=False), read_records(DATA / f"v1_{name}.csv.gz"))


@pytest.mark.parametrize("name", list(V2_CONFIGS))
def test_trainer_reproduces_the_uav_references(name):
    """Fast update, fused Adam (the default) against the autograd update's table."""
    assert_same_table(train(V2_CONFIGS[name](), progress=False), read_records(DATA / f"v2_{name}.csv.gz"))


if __name__ == "__main__":
    for algo in ALGOS:
        write_records(DATA / f"reference_fused_{algo}.csv.gz", train(reference_config(algo, True), progress=False))
