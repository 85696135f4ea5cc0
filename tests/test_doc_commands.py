"""Every command in the README and in docs/ works as written.

A page marks each shell block: ```bash for what runs on any machine set up by tools/setup.sh
(no hardware, no network), ```console for what needs hardware, a network, the set-up itself or a
running daemon. Each bash block runs here as written, in an empty folder, through this checkout's
`gesture-robot`; the links between the pages point at files that exist.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```", re.M | re.S)
#: Info strings a block may carry: shell blocks say whether they run here (bash) or not (console);
#: a block with none is refused, so no command can slip past both lists.
KNOWN_INFO = {"bash", "console", "text", "ini", "toml", "python", "json"}
LINK = re.compile(r"\]\(([^)#\s]+)(#[^)]*)?\)")


def _blocks(info: str) -> list[tuple[str, str]]:
    return [
        (f"{page.relative_to(ROOT)}:{page.read_text()[: match.start()].count(chr(10)) + 1}", match.group(2))
        for page in PAGES
        for match in FENCE.finditer(page.read_text())
        if match.group(1).strip() == info
    ]


def test_every_block_says_what_it_is() -> None:
    unknown = [
        (page.name, match.group(1))
        for page in PAGES
        for match in FENCE.finditer(page.read_text())
        if match.group(1).strip() not in KNOWN_INFO
    ]
    assert not unknown, f"blocks with no info string or one the test does not know (use bash or console): {unknown}"


def test_links_between_the_pages_point_at_files() -> None:
    broken = [
        (page.name, target)
        for page in PAGES
        for target, _ in LINK.findall(page.read_text())
        if "://" not in target and not (page.parent / target).exists()
    ]
    assert not broken, broken


@pytest.fixture(scope="module")
def shell_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """PATH with a `gesture-robot` that runs this checkout (`python3 -m gesture_robot`)."""
    bin_dir = tmp_path_factory.mktemp("bin")
    shim = bin_dir / "gesture-robot"
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m gesture_robot "$@"\n')
    shim.chmod(0o755)
    return {
        **os.environ,
        "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }


@pytest.mark.slow
@pytest.mark.parametrize(("where", "script"), _blocks("bash"), ids=[where for where, _ in _blocks("bash")])
def test_a_bash_block_runs_as_written(where: str, script: str, shell_env: dict[str, str], tmp_path: Path) -> None:
    if "espeak-ng" in script and shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng not installed (tools/setup.sh installs it)")
    done = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", script],
        cwd=tmp_path,
        env=shell_env,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert done.returncode == 0, f"{where}:\n{script}\n{done.stderr[-3000:]}"
