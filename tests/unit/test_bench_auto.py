"""The AUTO-07p benchmark's own pieces that need neither bifpy nor gfortran (fast)."""

import math
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
sys.path.insert(0, str(SCRIPTS))

import auto07p_engine as ae  # noqa: E402


@pytest.mark.parametrize("x", [math.pi, 1.7e-3, 1e5, -0.25, 3.0, 1.0 / 3.0])
def test_fortran_literal_reads_back_exactly(x):
    text = ae._f(x)
    assert text.count("d") == 1
    assert float(text.replace("d", "e")) == x


def test_start_table_sets_the_period_state_and_angle():
    s = np.linspace(0.0, 4 * math.pi, 9)
    omega = 500.0 + 10.0 * np.sin(s)
    rows = ae.start_table("rigid", s, omega[:, None], mean_speed=500.0)
    assert rows.shape == (9, 4)
    np.testing.assert_allclose(rows[:, 0], s / (4 * math.pi))
    np.testing.assert_allclose(rows[:, 1], omega / ae.OMEGA_REF)
    assert rows[0, 2] == 0.0 and rows[-1, 2] == pytest.approx(ae.OMEGA_REF / 500.0)
    np.testing.assert_allclose(rows[:, 3], s)


def test_bench_exits_2_with_install_hint_without_bifpy(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "bifpy", None)  # import bifpy -> ImportError
    monkeypatch.setitem(sys.modules, "bifpy.auto", None)
    monkeypatch.setattr(sys, "argv", ["bench_auto.py"])
    with pytest.raises(SystemExit) as exc:
        runpy.run_path(str(SCRIPTS / "bench_auto.py"), run_name="__main__")
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "apt-get install gfortran && pip install bifpy" in err[0]
