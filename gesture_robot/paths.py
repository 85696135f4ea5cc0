"""Where the project's data folders (robots/, config/, sim/) and shipped files live.

The package is installed editable from the repository (see README), so the top-level folders
sit next to the package. `GESTURE_ROBOT_HOME` overrides the root for unusual layouts.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
PACKAGE_DATA_DIR = PACKAGE_DIR / "data"


def project_root() -> Path:
    """The folder that holds robots/, config/ and sim/."""
    override = os.environ.get("GESTURE_ROBOT_HOME")
    return Path(override).resolve() if override else PACKAGE_DIR.parent


def robots_dir() -> Path:
    return project_root() / "robots"


def config_dir() -> Path:
    return project_root() / "config"


def sim_dir() -> Path:
    return project_root() / "sim"


def resolve_robot(name_or_path: str | Path) -> Path:
    """A robot given as a path, or as a name of a file in robots/ (`nao_sim` -> robots/nao_sim.toml)."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" and candidate.exists():
        return candidate
    shipped = robots_dir() / f"{candidate.stem if candidate.suffix == '.toml' else candidate}.toml"
    if shipped.exists():
        return shipped
    from gesture_robot.errors import ConfigError

    known = ", ".join(sorted(p.stem for p in robots_dir().glob("*.toml"))) or "none"
    raise ConfigError(name_or_path, None, "no such robot file",
                      f"give a path to a .toml file or one of the shipped robots: {known}")
