"""Random physical engines (scripts/reliability.py draws them: 1-8 cylinders, rigid and flexible,
within the ranges of real engines) through ``enginedyn steady``: exit status 0 or 3, never a
traceback, never a non-finite number in the output (docs/reliability.md). A derandomized small
sample without the fallback routes (bounded time); ``scripts/reliability.py`` runs the large one
with them."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from enginedyn import build_model, load_config
from tests.cli_helpers import one_line

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
import reliability  # noqa: E402


@settings(max_examples=3, derandomize=True, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), model=st.sampled_from(["rigid", "flexible"]), cylinders=st.integers(1, 8))
def test_random_engine_steady(seed, model, cylinders):
    config = reliability.random_engine(np.random.default_rng(seed), model=model, cylinders=cylinders)
    run = reliability.run_steady(config, fallback=False)
    assert run["code"] in (0, 3), run["stderr"]
    assert not run["non_finite"]
    if run["code"] == 3:
        one_line(run["stderr"])
        return
    result = run["result"]
    assert result["converged"] and result["self_check"]["passed"]
    if model == "rigid":  # Eq. 19 at the mean speed, up to the effect of the speed fluctuation
        balance = build_model(load_config(config)).energy_balance()
        assert result["mean_speed"] == pytest.approx(balance.speed(), rel=0.05)


def test_random_engines_are_valid_configs():
    """Every drawn engine passes validation (the sample above tests the solver, not the ranges)."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        config = reliability.random_engine(rng)
        assert load_config(config).cylinders == len(config["engine"]["firing_order"])
        assert json.dumps(config)
