"""The bundled configs: listed, found by file name outside a checkout, shipped by pyproject.toml."""

import tomllib

import pytest

import enginedyn
from enginedyn.cli import main
from tests.cli_helpers import one_line, run_cli
from tests.configs import CONFIGS, ROOT, raw_config

FILES = sorted(p.name for p in CONFIGS.glob("*.yaml"))


def test_every_config_file_is_bundled():
    assert FILES
    assert enginedyn.bundled_configs() == FILES


@pytest.mark.parametrize("name", ["four_cylinder_rigid", "four_cylinder_rigid.yaml"])
def test_bundled_config_path(name):
    path = enginedyn.bundled_config(name)
    assert path.read_text() == (CONFIGS / "four_cylinder_rigid.yaml").read_text()


@pytest.mark.parametrize("name", ["no_such_config", "../pyproject.toml", "configs/four_cylinder_rigid.yaml"])
def test_unknown_bundled_config(name):
    with pytest.raises(enginedyn.ConfigError, match="no bundled config"):
        enginedyn.bundled_config(name)


def test_load_config_by_bundled_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = enginedyn.load_config("four_cylinder_rigid.yaml", {"operating_point.mean_effective_pressure": "6 bar"})
    assert config.name == raw_config("four_cylinder_rigid.yaml")["name"]
    assert config.operating_point.mean_effective_pressure == 6e5


def test_local_file_wins_over_bundled(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = (CONFIGS / "four_cylinder_rigid.yaml").read_text().replace("name: ", "name: local copy of ", 1)
    (tmp_path / "four_cylinder_rigid.yaml").write_text(text)
    assert enginedyn.load_config("four_cylinder_rigid.yaml").name.startswith("local copy of ")


@pytest.mark.parametrize("source", ["four_cylinder_rigi.yaml", "four_cylinder_rigid", "sub/four_cylinder_rigid.yaml"])
def test_missing_file_is_not_a_bundled_name(source, tmp_path, monkeypatch):
    """Only an exact file name of a bundled config stands for it; a path with a directory never does."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(enginedyn.ConfigError, match="no such file"):
        enginedyn.load_config(source)


def test_cli_configs(tmp_path):
    proc = run_cli(["configs"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    lines = proc.stdout.splitlines()
    assert [line.split()[0] for line in lines] == FILES
    for line, file in zip(lines, FILES):
        assert line.endswith(raw_config(file)["name"])


def test_cli_bundled_name_outside_checkout(tmp_path):
    proc = run_cli(["validate", "four_cylinder_rigid.yaml"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "model: rigid" in proc.stdout


def test_cli_unknown_name(tmp_path, capsys):
    assert main(["validate", "four_cylinder_rigi.yaml"]) == 2
    one_line(capsys.readouterr().err, "four_cylinder_rigi.yaml", "no such file")


def test_pyproject_lists_every_package():
    """pyproject.toml lists its packages; a new subpackage must be added there to be installed."""
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "enginedyn").rglob("__init__.py")}
    assert packages | {"enginedyn.data.configs"} == set(setuptools["packages"])
    assert setuptools["package-dir"] == {"enginedyn.data.configs": "configs"}
    assert setuptools["package-data"] == {"enginedyn.data.configs": ["*.yaml"]}
    assert ROOT / setuptools["package-dir"]["enginedyn.data.configs"] == CONFIGS
