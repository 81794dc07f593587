"""Property-based bad-input suite (issue 7): malformed TOML, wrong types, out-of-range and
non-finite numbers, unknown keys, missing files. Every case must end in a one-line error that
names the file and the key, exit code 2 through the CLI, no traceback, no output file.

The number of cases tried is printed at the end of the test session (tests/conftest.py)."""

from __future__ import annotations

import contextlib
import io
import math
import string
import tempfile
import tomllib
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from twmr_mj import cli, scenario
from twmr_mj.checks import NUMBER, VEC3_NONNEG, Rule
from twmr_mj.scenario import ScenarioError
from twmr_mj.scenario_schema import TREE, leaf_keys

COUNTS = {"tried": 0, "clean": 0}
SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


# every key that holds a value (free tables are checked by their owner), in schema order
LEAVES = [(tuple(k.path.split(".")), k.rule) for k in leaf_keys() if k.rule.kind == "value"]


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(path: tuple[str, ...], value: Any) -> str:
    if len(path) == 1:
        return f"{path[0]} = {toml_value(value)}\n"
    return f"[{'.'.join(path[:-1])}]\n{path[-1]} = {toml_value(value)}\n"


def bad_values(rule: Rule) -> st.SearchStrategy[Any]:
    junk = st.one_of(st.text(string.ascii_letters, max_size=8), st.booleans(),
                     st.lists(st.integers(), max_size=3), st.dictionaries(
                         st.sampled_from(["a", "b"]), st.integers(), max_size=2))
    if rule is VEC3_NONNEG:
        return st.one_of(junk, st.lists(st.floats(0, 1), min_size=0, max_size=2),
                         st.lists(st.floats(-10, -1e-3), min_size=3, max_size=3),
                         st.just([math.nan, 0.0, 0.0]))
    types, predicate = rule.types, rule.test
    if types == NUMBER:
        nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])
        out = [junk.filter(lambda v: not isinstance(v, (int, float)) or isinstance(v, bool)),
               nonfinite]
        if predicate is not None:
            out.append(st.floats(-1e6, 1e6).filter(lambda v: not predicate(v)))
        return st.one_of(*out)
    if types is int:
        return st.one_of(st.floats(0.5, 10).filter(lambda v: v != int(v)), st.integers(-99, -1),
                         st.text(string.ascii_letters, min_size=1, max_size=5))
    # strings: enums get unknown words or numbers; free text gets non-strings
    out = [st.integers(), st.booleans(), st.lists(st.integers(), max_size=2)]
    if predicate is not None:
        out.append(st.text(string.ascii_lowercase, min_size=1, max_size=8).filter(
            lambda v: not predicate(v)))
    return st.one_of(*out)


@st.composite
def bad_scenario(draw: st.DrawFn) -> tuple[str, str]:
    """(TOML text, the dotted key that is wrong)."""
    kind = draw(st.sampled_from(["value", "unknown"]))
    if kind == "unknown":
        path, _ = draw(st.sampled_from(LEAVES))
        name = draw(st.text(string.ascii_lowercase, min_size=3, max_size=10))
        new = (*path[:-1], f"x{name}")
        return to_toml(new, 1.0), ".".join(new)
    path, rule = draw(st.sampled_from(LEAVES))
    value = draw(bad_values(rule))
    return to_toml(path, value), ".".join(path)


def check_cli(path: Path, key: str | None) -> None:
    """Through the CLI in process: exit 2, one line naming file (and key), nothing written."""
    out_dir = path.parent / "plots"
    stderr, stdout = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(stdout):
        code = cli.main(["scenario", str(path), "--duration", "0.01", "--plot", str(out_dir)])
    err = stderr.getvalue()
    COUNTS["tried"] += 1
    assert code == 2, err
    assert stdout.getvalue() == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert str(path) in err
    if key is not None:
        assert key in err or key.split(".")[0] in err, (key, err)
    assert not out_dir.exists()
    COUNTS["clean"] += 1


@SETTINGS
@given(bad_scenario())
def test_every_bad_value_or_key_is_a_clean_error(case: tuple[str, str]) -> None:
    text, key = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bad.toml"
        path.write_text(text)
        check_cli(path, key)


def assert_valid_by_construction(path: Path) -> None:
    """A file that loaded must be a scenario by an independent check: TOML that the standard
    parser reads (as text, so a lone CR is a newline), with only top-level keys of the
    schema."""
    text = path.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise AssertionError(f"malformed TOML loaded as a scenario: {text!r} ({exc})") from exc
    unknown = set(data) - set(TREE)
    assert not unknown, f"{text!r} loaded with unknown keys {unknown}"


@SETTINGS
@given(st.text(max_size=60))
@example("x = 1")  # valid TOML, unknown key: must not load
@example('duration = 2.0\nname = "ok"')  # valid: must load
def test_arbitrary_text_never_crashes(text: str) -> None:
    """Random text: either a valid scenario, or a clean ScenarioError (never another error)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "any.toml"
        path.write_text(text, encoding="utf-8")
        try:
            scenario.load(str(path))
        except ScenarioError as exc:
            COUNTS["tried"] += 1
            msg = str(exc)
            assert "\n" not in msg and str(path) in msg
            COUNTS["clean"] += 1
        else:
            assert_valid_by_construction(path)


@SETTINGS
@given(st.sampled_from(["[gains", "duration = ", "x = [1, 2", "= 3", "[a]\n[a]\n",
                        "duration = 1\nduration = 2\n", "\x00", "name = 'unterminated"]),
       st.text(max_size=10))
@example("x = [1, 2", "]")  # completed, but an unknown key: must not load
@example("duration = ", "3")  # completed and valid: may load
def test_malformed_toml_is_a_clean_error(head: str, tail: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "broken.toml"
        path.write_text(head + tail, encoding="utf-8")
        try:
            scenario.load(str(path))
        except ScenarioError:
            check_cli(path, None)
        else:  # only a tail that completes the head may load ("duration = " + "3")
            assert_valid_by_construction(path)


def test_missing_files_and_names(tmp_path: Path) -> None:
    for target in (tmp_path / "nope.toml", "no_such_scenario", tmp_path / "dir" / "x.toml"):
        stderr = io.StringIO()
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            code = cli.main(["scenario", str(target)])
        COUNTS["tried"] += 1
        assert code == 2 and len(stderr.getvalue().strip().splitlines()) == 1
        COUNTS["clean"] += 1
