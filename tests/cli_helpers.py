"""Running the command line in tests."""

import shutil
import subprocess
import sys
from pathlib import Path


def run_cli(argv: list[str], cwd: Path | None = None, console: bool = True) -> subprocess.CompletedProcess:
    """Run ``enginedyn ARGV`` (the console script if installed, else ``python -m enginedyn``)."""
    exe = shutil.which("enginedyn") if console else None
    cmd = [exe] if exe else [sys.executable, "-m", "enginedyn"]
    return subprocess.run([*cmd, *argv], capture_output=True, text=True, cwd=cwd, timeout=120)


def one_line(err: str, *expect: str) -> str:
    """The single stderr line, checked to hold every ``expect`` text and no traceback."""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one stderr line, got {err!r}"
    for text in expect:
        assert text in lines[0], f"{text!r} not in {lines[0]!r}"
    return lines[0]


def run_main(argv: list[str]) -> tuple[int, str, str]:
    """``enginedyn ARGV`` in this process (``enginedyn.cli.main``): ``(exit status, stdout, stderr)``."""
    import contextlib
    import io

    from enginedyn.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()
