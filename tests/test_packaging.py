"""A normal (non-editable) install works: the wheel carries models/ and scenarios/.

The quick tests check the resolver's order (``twmr_mj.paths``). The slow one builds a wheel from
a copy of the sources, looks inside it, installs it into a scratch folder and runs the package
from there, with the checkout off ``sys.path``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from twmr_mj import paths

ROOT = Path(__file__).resolve().parents[1]
# What the wheel must carry from each top-level folder (pyproject's package-data globs).
SHIPPED_SUFFIXES = {"models": {".xml", ".md", ".toml"},
                    "scenarios": {".toml", ".md", ".json"}}
CLEAN_ENV = {k: v for k, v in os.environ.items()
             if k not in (*paths.ENV_VARS.values(), "PYTHONPATH")}


# --- the resolver's order -----------------------------------------------------------------

@pytest.fixture
def dirs(tmp_path: Path) -> tuple[Path, Path, Path]:
    """An override folder, a package with package data, and a checkout, all distinct."""
    env_dir, package, checkout = tmp_path / "env", tmp_path / "pkg", tmp_path / "repo"
    for kind in ("models", "scenarios"):
        (env_dir / kind).mkdir(parents=True)
        (package / paths.PACKAGED[kind]).mkdir(parents=True)
        (checkout / kind).mkdir(parents=True)
    return env_dir, package, checkout


@pytest.mark.parametrize("kind", ["models", "scenarios"])
def test_environment_variable_wins(kind: paths.Kind, dirs: tuple[Path, Path, Path]) -> None:
    env_dir, package, checkout = dirs
    environ = {paths.ENV_VARS[kind]: str(env_dir / kind)}
    assert paths.data_dir(kind, environ=environ, package=package,
                          checkout=checkout) == env_dir / kind


@pytest.mark.parametrize("kind", ["models", "scenarios"])
def test_package_data_before_checkout(kind: paths.Kind, dirs: tuple[Path, Path, Path]) -> None:
    _, package, checkout = dirs
    for environ in ({}, {paths.ENV_VARS[kind]: ""}):  # an empty variable counts as unset
        assert paths.data_dir(kind, environ=environ, package=package,
                              checkout=checkout) == package / paths.PACKAGED[kind]


@pytest.mark.parametrize("kind", ["models", "scenarios"])
def test_checkout_last(kind: paths.Kind, dirs: tuple[Path, Path, Path]) -> None:
    _, package, checkout = dirs
    shutil.rmtree(package / paths.PACKAGED[kind])
    assert paths.data_dir(kind, environ={}, package=package, checkout=checkout) == checkout / kind


def test_unknown_kind() -> None:
    with pytest.raises(ValueError, match="models"):
        paths.data_dir("robots", environ={})  # type: ignore[arg-type]


@pytest.mark.skipif(any(v in os.environ for v in paths.ENV_VARS.values()),
                    reason="an override is set")
def test_editable_install_reads_the_checkout() -> None:
    """The tests run on an editable install (or the checkout on sys.path): no package data beside
    the sources, so both folders are the checkout's, which is where the shipped files are."""
    assert paths.data_dir("models", environ={}) == ROOT / "models"
    assert paths.data_dir("scenarios", environ={}) == ROOT / "scenarios"


# --- a wheel, installed outside the checkout ------------------------------------------------

def _copy_sources(dst: Path) -> Path:
    """What a build needs, copied: a build in the checkout would leave build/ behind, whose stale
    files setuptools puts into later wheels."""
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "*.checkpoint.json")
    for name in ("twmr_mj", "models", "scenarios"):
        shutil.copytree(ROOT / name, dst / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dst / name)
    return dst


def _run(args: list[str], cwd: Path, pythonpath: Path) -> subprocess.CompletedProcess[str]:
    env = {**CLEAN_ENV, "PYTHONPATH": str(pythonpath), "MPLBACKEND": "Agg"}
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=600,
                          check=False)


# Run in the installed copy: where everything comes from, every scenario loaded with each of
# its gains files, the plant built from the shipped MJCF, and the source hash.
CHECK = """
import json, sys, tomllib
from pathlib import Path
import twmr_mj
from twmr_mj import paths, plant, scenario
from twmr_mj.tuning.tune import source_hash
loaded = []
for name in scenario.list_scenarios():
    raw = tomllib.loads(scenario.resolve_path(name).read_text(encoding="utf-8"))
    for c in sorted(raw.get("gains_file", {})) or [None]:
        scenario.load(name, [f"controller={c}"] if c else [])
        loaded.append((name, c))
plant.Plant()
print(json.dumps({"package": twmr_mj.__file__, "models": str(paths.models_dir()),
                  "scenarios": str(paths.scenarios_dir()), "scene": str(plant.SCENE_XML),
                  "sys_path": [str(Path(p).resolve()) for p in sys.path],
                  "loaded": loaded, "hash": source_hash()}))
"""


@pytest.mark.slow
def test_wheel_installs_and_runs_outside_the_checkout(tmp_path: Path) -> None:
    src = _copy_sources(tmp_path / "src")
    dist, site, elsewhere = tmp_path / "dist", tmp_path / "site", tmp_path / "elsewhere"
    elsewhere.mkdir()
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps",
                            "-w", str(dist)], capture_output=True, text=True, timeout=600,
                           check=False, env=CLEAN_ENV)
    assert build.returncode == 0, build.stderr
    (wheel,) = dist.glob("twmr_mj-*.whl")

    # Inside the wheel: every model and scenario file (subfolders too), no plots, no restarts.
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {f"twmr_mj/{paths.PACKAGED[kind]}/{f.relative_to(src / kind).as_posix()}"
                for kind, suffixes in SHIPPED_SUFFIXES.items()
                for f in (src / kind).rglob("*") if f.is_file() and f.suffix in suffixes}
    assert {"twmr_mj/_models/twmr/scene.xml", "twmr_mj/_models/twmr/twmr.xml",
            "twmr_mj/_scenarios/circle.toml"} <= expected
    assert expected - names == set()
    data = {n for n in names if n.startswith(("twmr_mj/_models/", "twmr_mj/_scenarios/"))}
    assert data == expected, "files in the wheel that are not in models/ or scenarios/"
    assert not any(n.endswith((".png", ".checkpoint.json")) for n in names)
    # every subpackage of the source tree (a new one must be listed in pyproject's packages)
    packages = {f.relative_to(src).as_posix() for f in (src / "twmr_mj").rglob("__init__.py")}
    assert packages - names == set(), "subpackages missing from [tool.setuptools] packages"

    pip = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index",
                          "--target", str(site), str(wheel)], capture_output=True, text=True,
                         timeout=600, check=False, env=CLEAN_ENV)
    assert pip.returncode == 0, pip.stderr

    # The installed copy, run from a folder outside the checkout.
    res = _run([sys.executable, "-c", CHECK], elsewhere, site)
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout)
    for key in ("package", "models", "scenarios", "scene"):
        assert Path(got[key]).is_relative_to(site), (key, got[key])
    assert not {str(ROOT), str(ROOT / "twmr_mj")} & set(got["sys_path"]), "checkout on sys.path"
    shipped = sorted(p.stem for p in (src / "scenarios").glob("*.toml"))
    assert sorted({name for name, _ in got["loaded"]}) == shipped
    with_gains = [(f.stem, c) for f in sorted((src / "scenarios").glob("*.toml"))
                  for c in tomllib.loads(f.read_text(encoding="utf-8")).get("gains_file", {})]
    assert set(with_gains) <= {tuple(x) for x in got["loaded"]}

    # The source hash of a gains file is the same in the wheel and in a checkout of the sources.
    res_src = _run([sys.executable, "-c",
                    "from twmr_mj.tuning.tune import source_hash; print(source_hash())"],
                   elsewhere, src)
    assert res_src.returncode == 0, res_src.stderr
    assert res_src.stdout.strip() == got["hash"]

    cli = [sys.executable, "-m", "twmr_mj.cli"]
    listed = _run([*cli, "list"], elsewhere, site)
    assert listed.returncode == 0, listed.stderr
    assert [line.split()[0] for line in listed.stdout.splitlines()[1:] if line.strip()] == shipped
    run = _run([*cli, "scenario", "circle", "--duration", "1"], elsewhere, site)
    assert run.returncode == 0, run.stderr
    assert str(site / "twmr_mj" / "_scenarios" / "circle.toml") in run.stdout
    assert "ITAE" in run.stdout
    validate = _run([*cli, "validate", "--help"], elsewhere, site)
    assert validate.returncode == 0 and "usage" in validate.stdout, validate.stderr
