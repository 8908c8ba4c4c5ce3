"""The trainer against stored record tables: a guard for speed work, refactors and other CPUs.

Bit for bit is a property of the kernels (msr_tutorial.kernels; README, "Reproducibility"), so:

- `compatible/<name>.csv.gz` are the 12 reference runs below (`CASES`) made under the compatible
  kernels (`MSR_KERNELS=compatible`: oneMKL's COMPATIBLE branch, ATen's AVX2 kernels), with the
  kernels recorded in `compatible/KERNELS.json`. A subprocess trains the same runs under the same
  setting, and they must equal the tables **bit for bit** wherever those kernels are in force:
  every x86-64 CPU with AVX2 (checked on an AMD EPYC with AVX-512, natively and with ATen's
  AVX-512 kernels forced). Where they are not (arm64, no MKL, `ATEN_CPU_CAPABILITY=default`
  forced), the tolerance rule below.
- The earlier tables (`reference_*`, `v1_*`, `v2_*`) were made with native kernels on a CPU whose
  kernels were not recorded (their td_loss differs here from the first update); today's native
  run must be within the tolerance rule of them. `reference_*` were made before the speed work
  (autograd and a per-layer `torch.optim.Adam(foreach=True)`), `reference_fused_*` by the fused
  default; `v1_*` at commit 0fb18bd (before the restructuring, when MSR ran inside the replay
  buffer); `v2_*` by the autograd update when eq. 14 got its target term, Dueling DQN its two
  streams and LunarLander episodes explicit reset seeds.
- Same-machine identities are exact everywhere: the readable update (autograd, torch.optim.Adam)
  gives the fast update's table, fused or foreach.

**The tolerance rule** (`assert_within_rounding`): over each agent's first `TOLERANCE_EPISODES`
episodes every column but `td_loss` is exact and `td_loss` is within `TD_LOSS_RTOL` (relative).
Measured: another CPU's kernels move td_loss by at most 2.2e-7 relative in those episodes (5e-6
over all 60), and the first episode whose trajectory differs is 55 (a greedy action flipped by a
rounding). The rule fails on a changed hyper-parameter (γ 0.99 → 0.98: td_loss 6 % off from the
first update); it cannot see a one-ulp change of the update (the learning rate one float32 ulp
up moves td_loss by 1e-6, as another CPU does) — only the exact comparison can, and does.

**Only the first `TOLERANCE_EPISODES` episodes are trained** by the tests (`checked`): an agent's
first episodes do not depend on how many follow (an agent that finished keeps stepping, unrecorded),
so a run of 30 episodes is, row for row, the stored 60-episode table's rows of episodes 1-30
(`first`; the compatible tables' test compares them bit for bit on every case). Those rows are what
the tolerance rule reads anyway, and a kernel's or an update's change shows from the first update
on; the maze's later episodes are the long ones (1,608 of 11,313 steps in episodes 1-30 of
`reference_dqn`, 2,846 of 12,822 in `reference_fused_dueling`). The stored tables stay whole: `write_tables`
makes them with every episode.

After an intended change of learning, remake the compatible tables and say so in the commit:
    MSR_KERNELS=compatible python tests/test_reference.py
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from msr_tutorial import Config, kernels, read_records, train, write_records
from msr_tutorial.records import COLUMNS

pytestmark = pytest.mark.slow  # ../conftest.py: the tiers

DATA = Path(__file__).parent / "data"
COMPATIBLE = DATA / "compatible"
ALGOS = ("dqn", "double", "dueling")
TOLERANCE_EPISODES = 30
TD_LOSS_RTOL = 1e-5
"""The tolerance rule: 1e-5 is about 80 float32 ulps, 45 times the largest difference measured."""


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

CASES = {
    **{f"reference{'_fused' if f else ''}_{a}": (lambda a=a, f=f: reference_config(a, f))
       for a in ALGOS for f in (False, True)},
    **{f"v1_{k}": v for k, v in V1_CONFIGS.items()},
    **{f"v2_{k}": v for k, v in V2_CONFIGS.items()},
}
"""{table name: its run's config}: the reference runs (each a few seconds)."""


def assert_same_table(table, expected):
    assert list(table.columns) == list(COLUMNS)
    for col in COLUMNS:
        np.testing.assert_array_equal(table[col].to_numpy(), expected[col].to_numpy(), err_msg=col)


def first(table, episodes: int = TOLERANCE_EPISODES):
    """The rows of every agent's first `episodes` episodes, in the table's order, numbered from 0."""
    return table[table["episode"].to_numpy() <= episodes].reset_index(drop=True)


def assert_within_rounding(table, expected):
    """The tolerance rule (module docstring): over each agent's first TOLERANCE_EPISODES episodes,
    every column exact but td_loss, td_loss within TD_LOSS_RTOL."""
    assert list(table.columns) == list(COLUMNS)
    table, expected = first(table), first(expected)
    assert np.array_equal(table["episode"].to_numpy(), expected["episode"].to_numpy()), "episode"
    for col in COLUMNS:
        got, want = table[col].to_numpy(), expected[col].to_numpy()
        if col == "td_loss":
            np.testing.assert_allclose(got, want, rtol=TD_LOSS_RTOL, atol=0, err_msg=col)
        else:
            np.testing.assert_array_equal(got, want, err_msg=col)


def checked(name: str):
    """A reference case's config as the tests train it: its first TOLERANCE_EPISODES episodes."""
    config = CASES[name]()
    return dataclasses.replace(config, episodes=min(config.episodes, TOLERANCE_EPISODES))


@functools.cache
def native_table(name: str, **changes):
    """This process's run of a reference case, `checked` (native kernels unless MSR_KERNELS says otherwise)."""
    return train(dataclasses.replace(checked(name), **changes), progress=False)


def write_tables(out: Path, whole: bool = True) -> dict:
    """Train every case into `out`/<name>.csv.gz, with the kernels in force in `out`/KERNELS.json;
    `whole=False`: the cases as the tests train them (`checked`)."""
    out.mkdir(parents=True, exist_ok=True)
    for name, config in CASES.items():
        write_records(out / f"{name}.csv.gz", train(config() if whole else checked(name), progress=False))
    made_with = kernels.in_force()
    (out / "KERNELS.json").write_text(json.dumps(made_with, indent=2) + "\n")
    return made_with


@pytest.mark.parametrize("name", list(CASES))
def test_today_s_trainer_is_within_rounding_of_the_earlier_tables(name):
    assert_within_rounding(native_table(name), read_records(DATA / f"{name}.csv.gz"))


def test_a_shorter_run_is_the_first_episodes_of_a_longer_one():
    """What `checked` rests on, bit for bit: 15 episodes of a case are the rows of episodes 1-15 of its
    30-episode run (the maze's, with MSR and its baseline, and the UAV's)."""
    for name in ("reference_fused_dqn", "v2_uav_dqn"):
        short = train(dataclasses.replace(checked(name), episodes=TOLERANCE_EPISODES // 2), progress=False)
        assert_same_table(short, first(native_table(name), TOLERANCE_EPISODES // 2))


@pytest.mark.parametrize("fused", [False, True], ids=["foreach", "fused"])
@pytest.mark.parametrize("algo", ALGOS)
def test_autograd_update_equals_fast_update(algo, fused):
    """The readable update (autograd, torch.optim.Adam) and the fast one give the same table."""
    name = f"reference{'_fused' if fused else ''}_{algo}"
    assert_same_table(native_table(name, update="autograd"), native_table(name))


@pytest.mark.parametrize("algo", ALGOS)
def test_autograd_update_equals_fast_update_under_sgd(algo):
    """The same under plain SGD (torch.optim.SGD against the flat `dqn.SGD`), and SGD is not Adam."""
    name = f"reference_{algo}"
    sgd = native_table(name, optimizer="sgd")
    assert_same_table(native_table(name, optimizer="sgd", update="autograd"), sgd)
    assert not np.array_equal(sgd["td_loss"].to_numpy(), native_table(name)["td_loss"].to_numpy(), equal_nan=True)


def test_autograd_update_on_the_maze_with_msr():
    assert_same_table(native_table("v1_maze_autograd_ref", update="autograd"), native_table("v1_maze_autograd_ref"))


def test_the_tolerance_rule_catches_a_changed_hyperparameter():
    with pytest.raises(AssertionError, match="td_loss|steps|raw_return"):
        assert_within_rounding(native_table("reference_fused_dqn", gamma=0.98), native_table("reference_fused_dqn"))


def test_the_exact_comparison_catches_a_one_ulp_change_of_the_update():
    lr = CASES["reference_fused_dqn"]().lr
    one_ulp_up = float(np.nextafter(np.float32(lr), np.float32(1)))  # the learning rate, one float32 ulp up
    with pytest.raises(AssertionError, match="td_loss"):
        assert_same_table(native_table("reference_fused_dqn", lr=one_ulp_up), native_table("reference_fused_dqn"))


@pytest.fixture(scope="module", autouse=True)
def compatible_subprocess(tmp_path_factory):
    """The cases trained in a subprocess under the compatible kernels, started with this module's
    first test so that it runs on the other core while the tests below train in this process."""
    out = tmp_path_factory.mktemp("compatible")
    env = {**os.environ, kernels.ENV_VAR: "compatible"}
    with open(out / "stderr.txt", "w") as err:
        run = subprocess.Popen([sys.executable, __file__, "--checked", str(out)], env=env, stdout=subprocess.DEVNULL,
                               stderr=err)
    yield run, out
    if run.poll() is None:
        run.kill()
        run.wait()


@pytest.fixture(scope="module")
def compatible_run(compatible_subprocess):
    """(folder of the subprocess's tables, the kernels it computed with), once it has finished."""
    run, out = compatible_subprocess
    assert run.wait(timeout=900) == 0, (out / "stderr.txt").read_text()[-3000:]
    return out, json.loads((out / "KERNELS.json").read_text())


@pytest.mark.parametrize("name", list(CASES))
def test_the_compatible_kernels_reproduce_the_stored_tables(name, compatible_run):
    """Bit for bit where the tables' kernels are in force, else within rounding."""
    out, made_with = compatible_run
    stored = json.loads((COMPATIBLE / "KERNELS.json").read_text())
    table, expected = read_records(out / f"{name}.csv.gz"), read_records(COMPATIBLE / f"{name}.csv.gz")
    assert table["episode"].max() == checked(name).episodes
    if kernels.same_results(made_with, stored):
        assert_same_table(table, first(expected))
    else:
        warnings.warn(f"the compatible kernels are not in force here ({kernels.describe(made_with)}): "
                      f"{name} compared by the tolerance rule, not bit for bit", stacklevel=1)
        assert_within_rounding(table, expected)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--checked"]:  # the tests' subprocess
        write_tables(Path(sys.argv[2]), whole=False)
    elif kernels.in_force()["setting"] != "compatible":
        sys.exit("remake the stored tables under the compatible kernels: MSR_KERNELS=compatible python "
                 "tests/test_reference.py")
    else:
        print(write_tables(COMPATIBLE))
