"""One set of argument checks for the whole package: a count is an int, never a bool."""

import math

import numpy as np
import pytest

from msr_tutorial import Config, checks


@pytest.mark.parametrize("bad", [True, False, np.bool_(True), 1.0, "3", None, 0, -2])
def test_count_rejects_bools_floats_and_small_values(bad):
    with pytest.raises(ValueError, match=r"^episodes must be an integer >= 1, got "):
        checks.count(bad, "episodes")


def test_count_accepts_numpy_integers_and_returns_int():
    assert checks.count(np.int64(3), "n") == 3 and type(checks.count(np.int64(3), "n")) is int
    assert checks.count(0, "n", 0) == 0
    with pytest.raises(ValueError, match=r"in \[1, 5\]"):
        checks.count(6, "n", 1, 5)


@pytest.mark.parametrize("bad", [True, math.nan, math.inf, "1", None])
def test_real_rejects_bools_and_non_finite(bad):
    with pytest.raises(ValueError, match="^lr must be a finite number"):
        checks.real(bad, "lr")


def test_real_bounds_and_seed_range():
    assert checks.real(0.5, "gamma", 0, 1) == 0.5
    with pytest.raises(ValueError, match=r"gamma must be a finite number in \[0, 1\]"):
        checks.real(1.5, "gamma", 0, 1)
    with pytest.raises(ValueError, match="sigma must be a finite number > 0"):
        checks.real(0.0, "sigma", 0, low_open=True)
    assert checks.seed(2**63 - 1) == 2**63 - 1
    with pytest.raises(ValueError, match="seed must be an integer in"):
        checks.seed(2**63)


@pytest.mark.parametrize("kwargs, name", [
    ({"episodes": True}, "episodes"), ({"batch_size": True}, "batch_size"), ({"seeds": (2**63,)}, "seeds"),
    ({"seeds": (True,)}, "seeds"), ({"hidden": (100_000,)}, "hidden"), ({"msr": 1}, "msr"),
    ({"update": "numpy"}, "update"), ({"lr": True}, "lr"),
])
def test_config_uses_the_checks(kwargs, name):
    with pytest.raises(ValueError, match=f"^{name} must be"):
        Config(**kwargs)


def test_too_many_agents_is_one_clear_line():
    with pytest.raises(ValueError, match="split the seeds over several runs"):
        Config(seeds=range(20_000))
