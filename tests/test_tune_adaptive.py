"""``tune`` of the adaptive loops (absmc / abfsmc, issue 17): their gain vectors (the base's and
the law's four, with stated bounds), the tuned file applied through ``gains_file.<base>``, and
the command line."""

from __future__ import annotations

import concurrent.futures as cf
import tomllib
from pathlib import Path

import numpy as np
import pytest

from twmr_mj import cli, scenario
from twmr_mj.tuning import batch, gains, protocol, tune

LAW = ("gamma_v", "gamma_w", "eps_v", "eps_w")


@pytest.mark.parametrize(("adaptive", "base", "n", "inner"),
                         [("absmc", "bsmc", 12, 9), ("abfsmc", "bfsmc", 15, 12)])
def test_the_vector_is_the_base_s_and_the_law_s(adaptive: str, base: str, n: int,
                                                inner: int) -> None:
    vec = gains.gain_vector(adaptive)
    assert len(vec) == n and vec.controller == adaptive
    assert vec.specs[:-4] == gains.gain_vector(base).specs
    assert vec.keys[-4:] == tuple(f"{adaptive}.{k}" for k in LAW)
    defaults = scenario.DEFAULTS["gains"]
    x = vec.from_gains(defaults)  # the scenario's defaults lie inside the bounds
    assert np.all(vec.lb <= x) and np.all(x <= vec.ub)
    assert vec.to_gains(x)[adaptive] == {k: defaults[adaptive][k] for k in LAW}
    # behind the study's shared outer loop: the base's inner gains and the law (the budget
    # scales with it: particles d + 6)
    pv = protocol.protocol_vector(adaptive)
    assert len(pv) == inner and protocol.budget(len(pv))[0] == inner + 6
    assert {s.table for s in pv.specs} == {base, adaptive}


def test_a_tuned_adaptive_file_applies_through_the_base_s_gains_file(tmp_path: Path) -> None:
    sc = scenario.load("circle", ["controller=absmc", "duration=0.4"]).as_dict()
    vec = gains.gain_vector("absmc")
    config = tune.TuneConfig((sc,), vec, particles=4, iterations=2, seed=3)
    with cf.ThreadPoolExecutor(1) as ex:
        res = tune.tune(config, batch.ExecutorHandle(ex, 1, "threads"), engine="batch")
    assert res.runs == 8 and res.best_cost <= res.default_cost
    (tmp_path / "tuned").mkdir()
    paths = tune.write_outputs(res, tmp_path / "tuned" / "c_absmc.toml")
    text = paths[0].read_text()
    assert "gains_file.bsmc = " in text and "gains_file.absmc" not in text
    # a changed law (as a tune would find) reaches an absmc run through gains_file.bsmc
    doc = tomllib.loads(text)
    g = doc["gains"]
    g["absmc"]["gamma_v"] = 17.0
    gains.save_gains(paths[0], g, {"controller": "absmc"})
    run = tmp_path / "run.toml"
    run.write_text('trajectory = "circle"\ncontroller = "absmc"\n[gains_file]\n'
                   'bsmc = "tuned/c_absmc.toml"\n')
    got = scenario.load(run)
    assert got.gains["absmc"]["gamma_v"] == 17.0
    assert got.gains["bsmc"] == g["bsmc"] and got.gains["backstepping"] == g["backstepping"]
    # the same file for a bsmc run: its base tables only, the law ignored
    fixed = scenario.load(run, ["controller=bsmc"])
    assert fixed.gains["bsmc"] == g["bsmc"]
    assert fixed.gains["absmc"] == scenario.DEFAULTS["gains"]["absmc"]


def test_cli_tunes_an_adaptive_loop(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "a.toml"
    code = cli.main(["tune", "circle", "--controller", "abfsmc", "--particles", "3",
                     "--iterations", "2", "--set", "duration=0.3", "--workers", "1",
                     "--set", "gains.bfsmc.k_u_v=2.5", "--out", str(out), "--quiet"])
    assert code == 0
    printed = capsys.readouterr()
    assert "[gains.abfsmc] gamma_v = " in printed.out  # --set gains.bfsmc (K0) accepted
    doc = tomllib.loads(out.read_text())
    assert set(doc["gains"]) == {"backstepping", "bfsmc", "abfsmc"}
    assert doc["tuning"]["bounds"]["abfsmc.eps_w"] == [1e-3, 0.3]


def test_cli_refuses_an_unknown_adaptive_name(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["tune", "circle", "--controller", "abfsm"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "abfsm" in err and "absmc, abfsmc" in err and "Traceback" not in err
