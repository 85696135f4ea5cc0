"""Where the project's data folders (robots/, config/, sim/) and shipped files live.

The package is installed editable from the repository (see README), so the top-level folders
sit next to the package. `GESTURE_ROBOT_HOME` overrides the root for unusual layouts.

Shipped models live in the package (`gesture_robot/data/NAME.pt`, each with its card
`NAME.md`), so they travel with any install; `resolve_model` is the one place a `--model`
value (a name or a path) becomes a file.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
PACKAGE_DATA_DIR = PACKAGE_DIR / "data"
#: The model used when none is given: a shipped model's name.
DEFAULT_MODEL_NAME = "demo_model"
MODEL_SUFFIX = ".pt"


def project_root() -> Path:
    """The folder that holds robots/, config/ and sim/."""
    override = os.environ.get("GESTURE_ROBOT_HOME")
    return Path(override).resolve() if override else PACKAGE_DIR.parent


def robots_dir() -> Path:
    return project_root() / "robots"


def config_dir() -> Path:
    return project_root() / "config"


def default_config_path() -> Path:
    """config/default.toml: the one file that holds every config default."""
    return config_dir() / "default.toml"


def sim_dir() -> Path:
    return project_root() / "sim"


#: The user's cache folder (`user_cache_dir`): a path, or "off" (or empty) for no caching.
CACHE_ENV = "GESTURE_ROBOT_CACHE"
CACHE_OFF = "off"


def source_digest(folder: Path) -> str:
    """SHA-256 over the source of `folder`'s *.py files (names and bytes, in name order): what a
    cache keys its entries by so that any change to the code that computed them rebuilds them."""
    import hashlib

    digest = hashlib.sha256()
    for source in sorted(folder.glob("*.py")):
        digest.update(source.name.encode() + b"\0" + source.read_bytes() + b"\0")
    return digest.hexdigest()


def user_cache_dir() -> Path | None:
    """Where computed files are kept between runs (feature extraction, limb-range calibrations): `$GESTURE_ROBOT_CACHE`
    if set (`off` or empty: None, no caching), else `$XDG_CACHE_HOME/gesture-robot` (default `~/.cache/gesture-robot`).
    """
    setting = os.environ.get(CACHE_ENV)
    if setting is not None and setting.strip().lower() in (CACHE_OFF, ""):
        return None
    if setting:
        return Path(setting).expanduser()
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "gesture-robot"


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
    raise ConfigError(
        name_or_path, None, "no such robot file", f"give a path to a .toml file or one of the shipped robots: {known}"
    )


def shipped_model_path(name: str) -> Path:
    """Where the shipped model `name` lives (whether or not it is installed)."""
    return PACKAGE_DATA_DIR / f"{name}{MODEL_SUFFIX}"


def shipped_models() -> dict[str, Path]:
    """Name -> checkpoint of every model shipped in the package (`gesture_robot/data/NAME.pt`)."""
    return {path.stem: path for path in sorted(PACKAGE_DATA_DIR.glob(f"*{MODEL_SUFFIX}"))}


def model_card_path(model_path: Path) -> Path:
    """The card (Markdown) that describes a checkpoint: NAME.md beside NAME.pt."""
    return model_path.with_suffix(".md")


def resolve_model(name_or_path: str | Path | None = None) -> Path:
    """A `--model` value as a checkpoint file: an existing path, or the name of a shipped model.

    None gives the default model (`DEFAULT_MODEL_NAME`). An existing file wins over a shipped name,
    so a user's own `demo_model` file in the current folder is what they get.
    """
    if name_or_path is None or str(name_or_path) == "":
        name_or_path = DEFAULT_MODEL_NAME
    candidate = Path(name_or_path)
    if candidate.is_file():
        return candidate
    shipped = shipped_models()
    if str(name_or_path) in shipped:
        return shipped[str(name_or_path)]
    from gesture_robot.errors import CheckpointError

    known = ", ".join(shipped) or "none are installed"
    raise CheckpointError(
        f"{name_or_path}: no such model file and no shipped model of that name; give a "
        f"checkpoint written by `gesture-robot import-iva19` or `gesture-robot train`, or a "
        f"shipped model's name ({known}; `gesture-robot models` describes them)"
    )


def shown(path: str | os.PathLike[str]) -> str:
    """A path as a message shows it: bytes that are not UTF-8 (kept by Python as lone
    surrogates) as \\xNN escapes, so printing the message never fails and the name is recognisable; a
    surrogate no file system can hold (from JSON's "\\ud800") as its \\u escape."""
    try:
        return os.fsencode(path).decode("utf-8", errors="backslashreplace")
    except UnicodeEncodeError:
        return os.fspath(path).encode("utf-8", errors="backslashreplace").decode("utf-8")
