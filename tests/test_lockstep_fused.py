"""The compiled step loop (twmr_mj.lockstep.fused): MuJoCo errors and warnings stop one run.

The equality of every other path with the scalar loop (stops on a non-finite state, on the
tracking-error bound, shorter durations, slip, disturbances) is tests/test_lockstep_engine.py's.
"""

from __future__ import annotations

import copy
import ctypes
from typing import Any

import mujoco
import numpy as np
import pytest
from test_lockstep_engine import _assert_same, _scalar

from twmr_mj import loop, scenario
from twmr_mj.lockstep import engine, fused, run_batch

_CHUNK_INIT = engine._Chunk.__init__


def _break_model(monkeypatch: pytest.MonkeyPatch, tag: str, edit: Any) -> None:
    """Simulations whose scenario name is ``tag`` run on a copy of their model with
    ``edit(model)`` applied (from the same start state)."""

    def init(self: Any, *args: Any, **kwargs: Any) -> None:
        _CHUNK_INIT(self, *args, **kwargs)
        for i, sc in enumerate(self.scs):
            if sc.name == tag:
                m = copy.copy(self.models[i])
                edit(m)
                self.models[i] = m

    monkeypatch.setattr(engine._Chunk, "__init__", init)


def _scs(n: int, extra: tuple[str, ...] = ()) -> list[scenario.Scenario]:
    return [scenario.load("circle", ["duration=1.5", f"seed={s}", f'name="run{s}"', *extra])
            for s in range(n)]


def test_a_mujoco_error_stops_that_run_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    """mju_error inside mj_step (an invalid integrator): that run stops with MuJoCo's message
    at its first step, the others equal the scalar loop; MuJoCo's handler is restored."""
    slot = ctypes.c_void_p.in_dll(ctypes.CDLL(fused.LIB), "mju_user_error")
    before = slot.value

    def bad_integrator(m: mujoco.MjModel) -> None:
        m.opt.integrator = 77

    _break_model(monkeypatch, "run1", bad_integrator)
    scs = _scs(3)
    res = run_batch(scs)
    assert slot.value == before
    assert not res[1].completed
    assert res[1].stop_reason == "MuJoCo error: mj_step: invalid integrator"
    assert res[1].t_stop == 0.0 and res[1].counts["steps"] == 1
    for i in (0, 2):
        assert _assert_same(scs[i], res[i], _scalar(scs[i])) == 0.0


def test_a_mujoco_warning_stops_the_run_at_its_block_end(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Motors a million times too strong: qacc passes MuJoCo's bound, it warns
    (mjWARN_BADQACC) and resets the data, the state stays finite; the run stops at the end of
    its first 1000-step block, as the scalar loop on the same broken model does, and the
    others go on."""

    def strong_motors(m: mujoco.MjModel) -> None:
        m.actuator_gainprm[:, 0] *= 1e6

    _break_model(monkeypatch, "run0", strong_motors)
    make = loop._make_plant

    def broken_plant(sc: scenario.Scenario, params: Any, physics: str) -> Any:
        plant: Any = make(sc, params, physics)
        if sc.name == "run0":
            strong_motors(plant.model)
        return plant

    monkeypatch.setattr(loop, "_make_plant", broken_plant)
    scs = _scs(3, ("limits.max_error=1e6",))
    res = run_batch(scs)
    assert res[0].stop_reason.startswith("MuJoCo warning mjWARN_BADQACC")
    assert res[0].t_stop == pytest.approx(0.999)
    assert res[0].counts["mujoco_warnings"] > 0
    for sc, r in zip(scs, res, strict=True):
        assert _assert_same(sc, r, _scalar(sc)) == 0.0
    assert [r.completed for r in res] == [False, True, True]


def test_guarded_step_catches_the_error_and_goes_on() -> None:
    """The setjmp guard on its own: a failing model returns 1, then a good one steps."""
    xml = "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>"
    good = mujoco.MjModel.from_xml_string(xml)
    bad = mujoco.MjModel.from_xml_string(xml)
    bad.opt.integrator = 77
    d_good, d_bad = mujoco.MjData(good), mujoco.MjData(bad)
    with fused.errors_caught():
        assert fused._guarded_step(bad._address, d_bad._address, 3, fused.jump_buffer()) == 1
        assert fused._guarded_step(good._address, d_good._address, 3,
                                   fused.jump_buffer()) == 0
    msg = bytes(fused._MSG).split(b"\0", 1)[0].decode()
    assert msg == "mj_step: invalid integrator"
    ref = mujoco.MjData(good)
    mujoco.mj_step(good, ref, 3)
    assert d_good.time == ref.time and np.array_equal(d_good.qpos, ref.qpos)
    with pytest.raises(mujoco.FatalError, match="invalid integrator"):  # the bindings' own
        mujoco.mj_step(bad, d_bad)
