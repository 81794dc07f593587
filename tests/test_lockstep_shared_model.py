"""The lockstep engine's shared model (twmr_mj.lockstep.shared_model) and its clock-free step.

Oracle: each simulation's own model, as the engine builds it (``_Chunk.models``), and the
model the scalar loop compiles for the same plant (``plant.compiled_model``). After
``fused.load_fields`` has put a simulation's values in, the shared model must equal its own
byte for byte in every array field and in mjStatistic; equality of the runs' numbers with the
scalar loop is tests/test_lockstep_engine.py's (``test_run_tasks_equals_run_task`` runs three
plants in one chunk).
"""

from __future__ import annotations

import ctypes
from typing import Any

import mujoco
import numpy as np
import pytest

from twmr_mj import scenario
from twmr_mj.lockstep import engine, fused, run_batch
from twmr_mj.lockstep.shared_model import physics_plan
from twmr_mj.plant import compiled_model
from twmr_mj.scenario import from_dict
from twmr_mj.tuning import sweep

STAT = ("meaninertia", "meanmass", "meansize", "extent")


def _drawn_chunk(n_draws: int = 3, extra: tuple[str, ...] = ()) -> engine._Chunk:
    """A chunk of the spiral sweep's first draws, both sliding loops per draw (drawn masses,
    inertias, wheel friction: a model per draw, shared by its two runs)."""
    spiral = scenario.load("spiral", ["duration=0.2", *extra]).as_dict()
    bases = sweep.bases_for(spiral, ["bsmc", "bfsmc"])
    tasks = sweep.prepare_tasks(bases, sweep.make_draws(n_draws, 0))
    scs = [from_dict(t.scenario, "draw") for t in tasks]
    pps = [sc.plant_params() for sc in scs]
    return engine._Chunk(scs, pps, scs[0].nominal_params(), 1)


def _arrays(m: mujoco.MjModel) -> dict[str, bytes]:
    out = {}
    for name in dir(m):
        a = getattr(m, name, None)
        if not name.startswith("_") and isinstance(a, np.ndarray):
            out[name] = a.tobytes()
    return out


def _stat(m: mujoco.MjModel) -> tuple[Any, ...]:
    return tuple(getattr(m.stat, k) for k in STAT) + tuple(m.stat.center.tolist())


def test_the_shared_model_takes_each_simulations_values_byte_for_byte() -> None:
    ch = _drawn_chunk()
    plan = physics_plan(ch.models)
    group = plan.patch[0]
    assert (group >= 0).all() and len(set(group.tolist())) == 3  # one per draw
    assert (plan.addresses == plan.hot._address).all()
    assert 0 < plan.n_bytes < 2000  # a few hundred bytes, not the ~20 KB model buffer
    # round the simulations twice, in an order that changes group at every step
    for i in [0, 2, 4, 1, 3, 5, 5, 0]:
        fused.load_fields(int(group[i]), plan.patch)
        assert plan.patch[1][0] == group[i]
        assert _arrays(plan.hot) == _arrays(ch.models[i]), i
        assert _stat(plan.hot) == _stat(ch.models[i]), i
    # the chunk's own models are untouched by the loads
    assert _arrays(ch.models[0]) != _arrays(ch.models[2])


def test_each_simulations_model_has_its_plants_statistics() -> None:
    """mjStatistic (meaninertia scales the solver's tolerance) is the plant's own compiled
    model's, not the base model's, as in the scalar loop's Plant."""
    ch = _drawn_chunk()
    base = compiled_model(ch.scs[0].nominal_params())
    for sc, m in zip(ch.scs, ch.models, strict=True):
        own = compiled_model(sc.plant_params())
        assert _stat(m) == _stat(own)
        assert m.stat.meaninertia != base.stat.meaninertia


def test_one_plant_for_all_copies_nothing() -> None:
    scs = [scenario.load("circle", ["duration=0.2", f"seed={s}"]) for s in range(4)]
    ch = engine._Chunk(scs, [sc.plant_params() for sc in scs], scs[0].nominal_params(), 1)
    plan = physics_plan(ch.models)
    assert plan.n_bytes == 0 and plan.patch[2].size == 0
    assert plan.patch[0].tolist() == [0, 0, 0, 0]


def test_a_model_with_other_options_keeps_its_own() -> None:
    """A difference outside the array fields and mjStatistic (here mjOption's solver) is not
    copied: that simulation steps its own model, the others share one."""
    ch = _drawn_chunk(2)
    own = ch.models[3] = mujoco.MjModel.__copy__(ch.models[3])
    own.opt.solver = int(mujoco.mjtSolver.mjSOL_CG)
    plan = physics_plan(ch.models)
    assert plan.patch[0][3] == -1 and plan.addresses[3] == own._address
    assert plan.patch[0][:3].min() >= 0 and (plan.addresses[:3] == plan.hot._address).all()
    fused.load_fields(int(plan.patch[0][2]), plan.patch)
    assert plan.hot.opt.solver == ch.models[2].opt.solver != own.opt.solver


def test_torque_mode_and_friction_go_in_with_the_values() -> None:
    """Runs in torque mode (no motor gain or bias) beside voltage-mode ones, on one plant of
    other wheel friction: the shared model takes each one's actuator and friction rows."""
    scs = [scenario.load("circle", ["duration=0.2", "plant=\"torque\""]),
           scenario.load("circle", ["duration=0.2", "friction.right=0.02",
                                    "friction.left=0.01"]),
           scenario.load("circle", ["duration=0.2"])]
    ch = engine._Chunk(scs, [sc.plant_params() for sc in scs], scs[0].nominal_params(), 1)
    plan = physics_plan(ch.models)
    assert len(set(plan.patch[0].tolist())) == 3
    for i in (1, 0, 2, 0):
        fused.load_fields(int(plan.patch[0][i]), plan.patch)
        assert _arrays(plan.hot) == _arrays(ch.models[i])
    fused.load_fields(int(plan.patch[0][0]), plan.patch)
    assert not plan.hot.actuator_gainprm.any()


def test_mujocos_clock_is_off_in_the_loop_and_back_after() -> None:
    slot = ctypes.c_void_p.in_dll(ctypes.CDLL(fused.LIB), "mjcb_time")
    before = slot.value
    with fused.timer_off():
        assert slot.value is None
    assert slot.value == before
    with pytest.raises(RuntimeError), fused.timer_off():
        raise RuntimeError("boom")
    assert slot.value == before
    res = run_batch([scenario.load("circle", ["duration=0.05"])])
    assert res[0].completed and slot.value == before


def test_state_rows_move_by_memcpy_exactly_as_mj_set_and_get_state() -> None:
    """``fused.state_segments`` on the robot's model: non-empty (the fast path is the one the
    engine takes), and a row copied in and out by its segments is what MuJoCo's own
    mj_setState / mj_getState put in and read out, on random rows and after steps."""
    ch = _drawn_chunk(1)
    plan = physics_plan(ch.models)
    segs = fused.state_segments(plan.hot, ch.data)
    size = mujoco.mj_stateSize(plan.hot, fused.SPEC)
    assert segs.shape[0] >= 7 and int(segs[:, 2].sum()) == size * 8
    rng = np.random.default_rng(5)
    for _ in range(3):
        row = rng.standard_normal(size)
        fused._rows_in(segs, row.ctypes.data)
        back = np.zeros(size)
        mujoco.mj_getState(plan.hot, ch.data, back, fused.SPEC)
        assert np.array_equal(back, row)
        mujoco.mj_resetData(plan.hot, ch.data)
        mujoco.mj_setState(plan.hot, ch.data, ch.state[0], fused.SPEC)
        mujoco.mj_step(plan.hot, ch.data, 3)
        ours = np.zeros(size)
        fused._rows_out(segs, ours.ctypes.data)
        mujoco.mj_getState(plan.hot, ch.data, back, fused.SPEC)
        assert np.array_equal(ours, back) and ours[0] == ch.data.time > 0


def test_a_state_with_an_element_not_stored_as_doubles_keeps_mujocos_copy() -> None:
    """An equality constraint puts ``eq_active`` (bytes in mjData, doubles in the row) in the
    state: no segments, and the engine keeps mj_setState / mj_getState."""
    xml = ("<mujoco><worldbody><body name='a'><freejoint/><geom size='.1'/></body>"
           "<body name='b' pos='1 0 0'><freejoint/><geom size='.1'/></body></worldbody>"
           "<equality><weld body1='a' body2='b'/></equality></mujoco>")
    m = mujoco.MjModel.from_xml_string(xml)
    assert fused.state_segments(m, mujoco.MjData(m)).shape == (0, 3)
    plain = mujoco.MjModel.from_xml_string(xml.split("<equality>")[0] + "</mujoco>")
    assert fused.state_segments(plain, mujoco.MjData(plain)).shape[0] > 0
