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


def test_bench_auto_fold_exits_2_with_install_hint_without_bifpy(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "bifpy", None)
    monkeypatch.setitem(sys.modules, "bifpy.auto", None)
    monkeypatch.setattr(sys, "argv", ["bench_auto_fold.py"])
    with pytest.raises(SystemExit) as exc:
        runpy.run_path(str(SCRIPTS / "bench_auto_fold.py"), run_name="__main__")
    assert exc.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_solutions_reads_label_type_and_parameters(tmp_path):
    # two blocks: header of 12 integers (ITP, LAB at 3rd/4th, NROWPR at 9th, NPAR at 12th), NROWPR lines
    par = [5.1, 0.14, 500.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    lines = []
    for lab, itp in ((2, 5), (3, 9)):
        body = ["0.0 1.0 2.0", "1 2", "0.0 0.0", "0.0 0.0 0.0"]
        body += [" ".join(f"{v:.10E}" for v in par[:7]), " ".join(f"{v:.10E}" for v in par[7:])]
        lines.append(f"1 {lab} {itp} {lab} 2 1 1 3 {len(body)} 1 4 {len(par)}")
        lines.extend(body)
    (tmp_path / "fort.8").write_text("\n".join(lines) + "\n")
    found = ae.solutions(tmp_path / "fort.8")
    assert [(s.label, s.type) for s in found] == [(2, 5), (3, 9)]
    np.testing.assert_array_equal(found[0].par, par)


def test_single_cylinder_fortran_has_k0_as_a_parameter():
    import enginedyn

    root = SCRIPTS.parent
    model = enginedyn.build_model(enginedyn.load_config(root / "configs" / "single_cylinder_soft_coupling.yaml"))
    data = ae.EngineData.from_model(model)
    start = ae.start_state(data, 700.0)
    assert start.shape == (3,) and start[0] == pytest.approx(ae.TWIST_SCALE * (2.0 + 0.02 * 700.0) / 500.0)
    source = ae.fortran_source(data, 6.0, start)
    assert "NCYL = 1" in source and "K0 = PAR(3)" in source and "PAR(3) = 500.0d0" in source
    c0a, c0b = data.damping_law("output_damping")
    assert c0a == 0.0 and c0b * math.sqrt(500.0) == pytest.approx(model.derived()["output_damping"])
