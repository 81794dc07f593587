"""Where the robot models and the scenarios are: one resolver for both.

The folders ``models/`` and ``scenarios/`` live at the top of the repository. A wheel (``pip
install .``) ships them inside the package as ``twmr_mj/_models`` and ``twmr_mj/_scenarios``
(``pyproject.toml`` maps them with ``package-dir``); an editable install (``pip install -e .``)
has no such folders next to the package and reads the checkout's. The order, first match wins:

1. the environment variable (``$TWMR_MJ_MODELS``, ``$TWMR_MJ_SCENARIOS``), if set and not empty;
2. the package data of an installed wheel (found with ``importlib.resources``);
3. the checkout: the folder beside the ``twmr_mj`` package.

``$TWMR_MJ_MODELS`` names a folder holding ``twmr/scene.xml``; ``$TWMR_MJ_SCENARIOS`` a folder of
scenario TOML files (with their ``tuned/`` gains files, when the scenarios refer to them).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Literal

Kind = Literal["models", "scenarios"]

ENV_VARS: dict[str, str] = {"models": "TWMR_MJ_MODELS", "scenarios": "TWMR_MJ_SCENARIOS"}
"""The environment variable that overrides each folder."""

PACKAGED: dict[str, str] = {"models": "_models", "scenarios": "_scenarios"}
"""Each folder's name inside an installed ``twmr_mj`` package."""


def _package_root() -> Path | None:
    """The installed ``twmr_mj`` package's folder, when it is one on the file system."""
    root = resources.files("twmr_mj")
    return root if isinstance(root, Path) else None


def data_dir(kind: Kind, *, environ: Mapping[str, str] | None = None,
             package: Path | None = None, checkout: Path | None = None) -> Path:
    """The folder of ``kind`` (``"models"`` or ``"scenarios"``), in the order of the module doc.

    Args:
        kind: which folder.
        environ: the environment to read (default ``os.environ``).
        package: the package folder to look in for package data (default: ``twmr_mj``'s own).
        checkout: the repository root to fall back on (default: the folder above ``package``'s
            source, i.e. the checkout of an editable install).

    Returns:
        The folder. The checkout's is returned even when it does not exist, so that the error
        a caller raises names the path it looked for.

    Raises:
        ValueError: ``kind`` is neither ``"models"`` nor ``"scenarios"``.
    """
    if kind not in ENV_VARS:
        raise ValueError(f"kind must be 'models' or 'scenarios', got {kind!r}")
    value = (os.environ if environ is None else environ).get(ENV_VARS[kind])
    if value:
        return Path(value)
    pkg = _package_root() if package is None else package
    if pkg is not None and (pkg / PACKAGED[kind]).is_dir():
        return pkg / PACKAGED[kind]
    if checkout is None:
        checkout = Path(__file__).resolve().parents[1]
    return checkout / kind


def models_dir() -> Path:
    """The models folder (holds ``twmr/scene.xml``)."""
    return data_dir("models")


def scenarios_dir() -> Path:
    """The scenarios folder (``*.toml``, gains files in ``tuned/``)."""
    return data_dir("scenarios")
