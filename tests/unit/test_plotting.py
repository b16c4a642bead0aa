"""Plots for notebooks: drawn into the caller's Axes, files only on request, the backend left alone."""

import importlib
import inspect
import io
import os
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest

import enginedyn
from enginedyn import plotting
from enginedyn.cli import main
from tests.configs import CONFIGS

P_EFF = "operating_point.mean_effective_pressure"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def rigid():
    return enginedyn.load_config(CONFIGS / "four_cylinder_rigid.yaml")


@pytest.fixture(scope="module")
def orbit(rigid):
    return enginedyn.steady_state(rigid)


@pytest.fixture(scope="module")
def branch(rigid):
    return enginedyn.continuation(rigid, P_EFF, 8e5, 9e5, max_points=3, progress=False)


@pytest.fixture(scope="module")
def sensitivities(rigid):
    return enginedyn.sensitivity(rigid)


@pytest.fixture(scope="module")
def modal():
    return enginedyn.modes(enginedyn.load_config(CONFIGS / "four_cylinder_flexible.yaml"))


@pytest.fixture
def svg_backend():
    """A backend other than the Agg of the test session (a notebook's), restored afterwards."""
    before = matplotlib.get_backend()
    plt.close("all")
    matplotlib.use("svg")
    yield "svg"
    plt.close("all")
    matplotlib.use(before)


def test_two_plots_into_one_figure_write_nothing_and_keep_the_backend(tmp_path, monkeypatch, svg_backend, orbit,
                                                                      branch):
    monkeypatch.chdir(tmp_path)
    importlib.reload(plotting)  # the import selects no backend either
    fig, (left, right) = plt.subplots(1, 2)

    assert plotting.plot_steady_state(orbit, ax=left) is fig
    assert plotting.plot_branch(branch, ax=right) is fig

    assert matplotlib.get_backend() == svg_backend
    assert plt.get_fignums() == [fig.number] and fig.axes == [left, right]
    assert list(tmp_path.iterdir()) == []
    crank = next(line for line in left.get_lines() if line.get_label() == "crank")
    np.testing.assert_array_equal(crank.get_xdata(), orbit.waveforms["crank_angle_deg"])
    np.testing.assert_array_equal(crank.get_ydata(), orbit.waveforms["speed"])
    assert left.get_xlim() == (0.0, 720.0)
    cols = branch.columns()
    segments = right.get_lines()[:len(cols["value"]) - 1]
    np.testing.assert_array_equal(np.concatenate([s.get_xdata() for s in segments]),
                                  np.repeat(cols["value"], 2)[1:-1])
    np.testing.assert_array_equal(np.concatenate([s.get_ydata() for s in segments]),
                                  np.repeat(cols["mean_speed"], 2)[1:-1])
    assert right.get_xlabel() == P_EFF


def test_path_writes_a_png_and_closes_the_new_figure(tmp_path, modal):
    png = tmp_path / "campbell.png"
    fig = plotting.plot_campbell(modal, path=png, max_speed_rpm=6000.0)

    assert png.read_bytes().startswith(PNG_SIGNATURE)
    assert os.listdir(tmp_path) == ["campbell.png"]  # no temporary file left beside it
    assert fig.number not in plt.get_fignums()
    first = next(line for line in fig.axes[0].get_lines() if line.get_label().startswith("mode 1:"))
    np.testing.assert_allclose(first.get_ydata(), modal.natural_frequencies_hz[0])
    again = io.BytesIO()
    fig.savefig(again, format="png")
    assert again.getvalue().startswith(PNG_SIGNATURE)


def test_path_with_the_callers_axes_writes_their_figure_and_keeps_it_open(tmp_path, sensitivities):
    names = [n for n in sensitivities.values if sensitivities.derivatives.get(n)]
    fig, axes = plt.subplots(1, len(names))
    try:
        assert plotting.plot_tornado(sensitivities, ax=axes, path=tmp_path / "tornado.png", top=5) is fig

        assert (tmp_path / "tornado.png").read_bytes().startswith(PNG_SIGNATURE)
        assert fig.number in plt.get_fignums()
        assert fig.get_suptitle() == ""  # the figure's title is the caller's
        for ax, name in zip(axes, names):
            assert len(ax.patches) == 5
            largest = next(e for _, e, _ in sensitivities.ranked(name) if e is not None)
            assert ax.patches[-1].get_width() == largest  # on top
    finally:
        plt.close(fig)


def test_wrong_number_of_axes(sensitivities):
    fig, ax = plt.subplots()
    try:
        with pytest.raises(ValueError, match="needs 3 Axes"):
            plotting.plot_tornado(sensitivities, ax=ax)
    finally:
        plt.close(fig)


def test_every_plot_takes_ax_and_path_keywords():
    functions = {name: f for name, f in inspect.getmembers(plotting, inspect.isfunction) if name.startswith("plot_")}
    assert {"plot_steady_state", "plot_branch", "plot_tornado", "plot_campbell", "plot_frequency_response",
            "plot_response_families", "plot_identification"} <= set(functions)
    for function in functions.values():
        parameters = inspect.signature(function).parameters
        for name in ("ax", "path"):
            assert parameters[name].kind is inspect.Parameter.KEYWORD_ONLY, function.__name__
            assert parameters[name].default is None, function.__name__


def test_only_the_command_line_selects_a_backend():
    package = Path(enginedyn.__file__).parent
    for source in package.rglob("*.py"):
        if source.name != "cli.py":
            text = source.read_text()
            assert "matplotlib.use(" not in text and "switch_backend" not in text, source


@pytest.mark.parametrize("preset, expected", [(None, "Agg"), ("svg", "svg")])
def test_command_line_selects_agg_unless_mplbackend_is_set(monkeypatch, capsys, preset, expected):
    environ = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    if preset is not None:
        environ["MPLBACKEND"] = preset
    monkeypatch.setattr(os, "environ", environ)
    assert main(["steady"]) == 2  # no config: an input error after the backend is chosen
    assert environ["MPLBACKEND"] == expected
