"""The README's shell examples run on what a clone has (issue 25).

Every ```bash block of README.md runs, command by command, in a scratch
folder that holds a link to the repository's ``data/`` and whatever the
earlier commands made; each command must exit 0.  Optional parts in square
brackets are left out, comments are dropped.  Not run: the set-up block (it
installs Debian packages) and ``view`` (an interactive window).  The blocks
are slow (``-m slow``); a fast test checks, without running anything, that
every file a command reads is in the clone or made by an earlier command.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
_FILE = re.compile(r"\.(ply|obj|stl|off|npz|npy|srz|png|toml)$")
_OUTPUT_OPTS = {"-o", "--output", "--render", "--surface", "--permutation"}


def _blocks() -> list[tuple[str, str, str]]:
    """(section, language, text) of every fenced block, in order."""
    out, section = [], ""
    for m in re.finditer(r"^(#{2,3} [^\n]*)$|^```(\w*)\n(.*?)^```", README.read_text(), re.S | re.M):
        if m.group(1):
            section = m.group(1).lstrip("# ").strip()
        else:
            out.append((section, m.group(2), m.group(3)))
    return out


def _commands(text: str) -> list[str]:
    """The block's commands: continuations joined, comments and [optional] parts dropped."""
    cmds = []
    for line in text.replace("\\\n", " ").splitlines():
        line = re.sub(r"(^|\s)#.*$", "", line)  # README comments follow a space
        line = re.sub(r"\[[^\]]*\]", "", line).strip()
        if line:
            cmds.append(" ".join(line.split()))
    return cmds


def _runnable(cmd: str) -> bool:
    return not cmd.startswith(("tools/setup", "spectral-relief view"))


def _shell_blocks():
    blocks = _blocks()
    out = []
    for i, (section, lang, text) in enumerate(blocks):
        if lang != "bash" or not any(_runnable(c) for c in _commands(text)):
            continue
        # a block that uses a file another block shows (the batch's job.toml) gets it
        files = {}
        for _, lang2, text2 in blocks[:i]:
            first = text2.splitlines()[0] if text2.strip() else ""
            if lang2 == "toml" and first.startswith("# ") and first[2:].strip().endswith(".toml"):
                files[first[2:].strip()] = text2
        # Both blocks are slow: the command line's 177 s, the batch's 17 s (2 cores, load ~8)
        out.append(pytest.param(_commands(text), files, id=f"{i}-{section[:30]}",
                                marks=[pytest.mark.slow]))
    return out


def _tokens(cmd: str) -> list[list[str]]:
    return [shlex.split(part) for part in cmd.split("|")]


def test_readme_commands_use_files_a_clone_has():
    made: set[str] = set()
    for _, lang, text in _blocks():
        if lang == "toml":
            first = text.splitlines()[0]
            if first.startswith("# "):
                made.add(first[2:].strip())
        if lang != "bash":
            continue
        for cmd in filter(_runnable, _commands(text)):
            for words in _tokens(cmd):
                outs = {w for a, w in zip(words, words[1:]) if a in _OUTPUT_OPTS}
                for w in words:
                    if _FILE.search(w) and w not in outs and "{i}" not in w:
                        assert w in made or (REPO / w).is_file(), \
                            f"README: {cmd!r} reads {w}, which a clone does not have"
                made |= {w.replace("{i}", "0") for w in outs}


@pytest.fixture
def shell_env(tmp_path):
    """A scratch folder with ``data/`` linked, ``spectral-relief`` on PATH running this checkout."""
    (tmp_path / "data").symlink_to(REPO / "data")
    bin_dir = tmp_path / ".bin"
    bin_dir.mkdir()
    shim = bin_dir / "spectral-relief"
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m spectral_relief.cli.main "$@"\n')
    shim.chmod(0o755)
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
           "PYTHONPATH": str(REPO), "SPECTRAL_RELIEF_CACHE": str(tmp_path / ".cache")}
    return tmp_path, env


@pytest.mark.parametrize("commands, files", _shell_blocks())
def test_readme_shell_block_runs(commands, files, shell_env):
    folder, env = shell_env
    for name, text in files.items():
        (folder / name).write_text(text)
    for cmd in filter(_runnable, commands):
        r = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], cwd=folder, env=env,
                           capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, f"README command {cmd!r} exited {r.returncode}: {r.stderr[-1500:]}"
