"""The switching gains over time (issue 17): the frame's ``k_v``, ``k_w`` are the gains the
inner loop used at that step, and the .rrd (``plots/gains``) and .mcap (``/frame``) carry them.

Oracle for the adaptive loops: the law itself (``adaptive.plestan_step``, the projection and
the held growth) run again over the recorded surfaces s1, s2 and saturation flags of every
step, from K0: it must give the recorded K of every step bit for bit."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_recorders import mcap_messages, rrd_columns

from twmr_mj import loop, scenario
from twmr_mj.controllers.adaptive import plestan_step
from twmr_mj.loop import FRAME_INDEX, TraceRecorder
from twmr_mj.recorders.mcap_sink import McapRecorder, decode_frame
from twmr_mj.recorders.rerun_sink import RerunSession

LAW = ["gamma_v=25.0", "gamma_w=25.0", "eps_v=0.01", "eps_w=0.01", "k_max_ratio=2.0"]


def _adaptive(controller: str, duration: float = 2.0) -> scenario.Scenario:
    return scenario.load("infinity", [f"controller={controller}", f"duration={duration}",
                                      "faults.voltage_limit_left=8.0",  # some held growth
                                      *(f"gains.{controller}.{x}" for x in LAW)])


def _replay_law(sc: scenario.Scenario, cols: dict[str, np.ndarray]) -> np.ndarray:
    """K_n of every step from the recorded s_{n-1}, saturated_{n-1} (module docstring)."""
    base = {"absmc": ("bsmc", "k_v", "k_w"), "abfsmc": ("bfsmc", "k_u_v", "k_u_w")}
    table, gv, gw = base[sc.controller]
    law = sc.gains[sc.controller]
    out = np.empty((len(cols["t"]), 2))
    for ch, (k0_key, s_key, sfx) in enumerate(((gv, "s1", "v"), (gw, "s2", "w"))):
        k0 = sc.gains[table][k0_key]
        k = k0
        lo, hi = law["k_min_ratio"] * k0, law["k_max_ratio"] * k0
        for n in range(len(cols["t"])):
            if n:
                k = plestan_step(k, k0, float(cols[s_key][n - 1]), sc.control_dt,
                                 law[f"gamma_{sfx}"], law[f"eps_{sfx}"], lo, hi,
                                 bool(cols["saturated"][n - 1]))
            out[n, ch] = k
    return out


@pytest.mark.parametrize("controller", ["absmc", "abfsmc"])
def test_the_recorded_gains_are_the_law_s_every_step(controller: str) -> None:
    sc = _adaptive(controller)
    trace = TraceRecorder(None)
    loop.run(sc, recorders=[trace])
    cols = trace.columns()
    got = np.column_stack([cols["k_v"], cols["k_w"]])
    want = _replay_law(sc, cols)
    np.testing.assert_array_equal(got, want)
    assert np.all(np.ptp(got, axis=0) > 1e-3 * got[0])  # the law moved both gains,
    assert np.any(np.diff(got, axis=0) < 0) and np.any(np.diff(got, axis=0) > 0)  # both ways
    assert np.any(cols["saturated"] > 0)


def test_fixed_gain_loops_record_their_constant_gains() -> None:
    for c, keys in (("bsmc", ("k_v", "k_w")), ("bfsmc", ("k_u_v", "k_u_w"))):
        sc = scenario.load("circle", [f"controller={c}", "duration=0.3"])
        trace = TraceRecorder(None)
        loop.run(sc, recorders=[trace])
        cols = trace.columns()
        for field, key in zip(("k_v", "k_w"), keys, strict=True):
            assert set(cols[field].tolist()) == {sc.gains[c][key]}, (c, field)
    trace = TraceRecorder(None)
    loop.run(scenario.load("circle", ["controller=pi", "duration=0.1"]), recorders=[trace])
    assert all(math.isnan(v) for v in trace.columns()["k_v"])


def test_rrd_and_mcap_carry_the_gains(tmp_path: Path) -> None:
    sc = _adaptive("absmc", 1.5)
    rrd, mcap = tmp_path / "run.rrd", tmp_path / "run.mcap"
    session = RerunSession(save=rrd)
    rec = session.recorder()
    shown = TraceRecorder(rec.rate)  # the frames the rerun recorder got (50 Hz)
    every = TraceRecorder(None)  # the MCAP recorder's (every step)
    loop.run(sc, recorders=[rec, shown, McapRecorder(mcap), every])
    session.close()
    sim = shown.columns()
    gains = rrd_columns(rrd, "/plots/gains")
    assert gains["sim_time"] == pytest.approx(sim["t"], abs=1e-9)
    np.testing.assert_array_equal(gains["Scalars:scalars"],
                                  np.column_stack([sim["k_v"], sim["k_w"]]))
    assert np.ptp(gains["Scalars:scalars"][:, 0]) > 0
    frames = np.array([decode_frame(d) for _, d in mcap_messages(mcap)["/frame"]])
    all_cols = every.columns()
    np.testing.assert_array_equal(frames[:, FRAME_INDEX["k_v"]], all_cols["k_v"])
    np.testing.assert_array_equal(frames[:, FRAME_INDEX["k_w"]], all_cols["k_w"])
