"""The package passes ruff (numpydoc docstring rules) and mypy (issue 26).

Both tools read their settings from pyproject.toml; each test is skipped only
when its tool is not installed.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str) -> list[str]:
    exe = shutil.which(name)
    if exe:
        return [exe]
    try:
        __import__(name)
    except ImportError:
        pytest.skip(f"{name} is not installed")
    return [sys.executable, "-m", name]


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)


def test_ruff_is_clean():
    res = _run(_tool("ruff") + ["check", "spectral_relief"])
    assert res.returncode == 0, res.stdout + res.stderr


def test_mypy_is_clean():
    res = _run(_tool("mypy") + ["spectral_relief"])
    assert res.returncode == 0, res.stdout + res.stderr
