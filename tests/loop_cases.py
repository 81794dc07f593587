"""Short closed-loop runs of ``loop.py`` and their numbers, for the mutation tests of
``loop.py`` (tests/README.md, "Mutation testing"): ``CASES`` are short scenarios that between
them reach every branch of the control step (the three estimators, both plants, the five inner
loops, noise, dropouts, outliers, encoder noise, voltage limits, the three disturbances inside
their windows, a second reference block, both stops); ``loop_golden.json`` holds what a run of
each reports (metrics, counts, stop reason and time).

The numbers are not the scalar loop's own say-so: ``tests/test_loop_golden.py`` checks that
the batch engine (``twmr_mj.lockstep``, the second implementation of the step) gives the same
ones, and ``tests/test_mutation_kills_loop_units.py`` that ``loop.run`` does. Regenerate, after
a change of the step's semantics, with ``python tests/loop_cases.py`` (it refuses to write
numbers the two engines disagree on).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

GOLDEN = Path(__file__).with_name("loop_golden.json")

SHORT = "duration=0.3"
CASES: dict[str, tuple[str, list[str]]] = {
    "bsmc_ekf_offset": ("circle", [SHORT, "controller=bsmc", "seed=7", "initial_offset.x=0.05",
                                   "initial_offset.theta=-0.3"]),
    "bfsmc_truth_torque": ("circle", [SHORT, "controller=bfsmc", "estimator=truth",
                                      "plant=torque", "initial_offset.x=-0.3"]),
    "pi_measured_encoders": ("infinity", [SHORT, "controller=pi", "estimator=measurement",
                                          "sensors.pose_rate=50.0", "friction.right=0.05",
                                          "sensors.encoder_noise_std=0.02"]),
    "absmc_faults": ("spiral", [SHORT, "controller=absmc", "plant_change.m=13.0",
                                "faults.voltage_limit_left=3.0",
                                "faults.outlier_probability=0.2", "faults.outlier_size=0.3",
                                "faults.dropout_probability=0.1", "faults.dropout_start=0.1",
                                "faults.dropout_end=0.15", "sensors.pose_rate=200.0",
                                "initial_offset.x=-0.4"]),
    "abfsmc_force": ("square", [SHORT, "controller=abfsmc", "disturbances.force.fx=5.0",
                                "disturbances.force.fx_start=0.1",
                                "disturbances.force.fx_end=0.2", "disturbances.force.fy=-3.0",
                                "disturbances.force.fy_start=0.15",
                                "disturbances.force.fy_end=0.25"]),
    "slip_and_torque": ("stair", [SHORT, "controller=bsmc",
                                  "disturbances.slip.vx=0.05", "disturbances.slip.vx_start=0.1",
                                  "disturbances.slip.vx_end=0.2", "disturbances.slip.vy=-0.03",
                                  "disturbances.slip.vy_start=0.15",
                                  "disturbances.slip.vy_end=0.25",
                                  "disturbances.torque.step=0.3",
                                  "disturbances.torque.step_until=0.1",
                                  "disturbances.torque.sine_amplitude=0.2",
                                  "disturbances.torque.sine_omega=30.0"]),
    "two_reference_blocks": ("infinity", ["duration=1.2", "controller=bsmc",
                                          "initial_offset.y=0.1"]),
    "nan_stop": ("circle", [SHORT, "controller=pi", "faults.nan_at=0.2"]),
    "error_bound_stop": ("circle", [SHORT, "controller=bsmc", "limits.max_error=0.12",
                                    "initial_offset.x=-0.1"]),
}


def runs() -> dict[str, dict[str, object]]:
    """What ``loop.run`` reports for every case (the numbers ``loop_golden.json`` holds)."""
    from twmr_mj import loop, scenario

    out: dict[str, dict[str, object]] = {}
    for key, (name, sets) in CASES.items():
        r = loop.run(scenario.load(name, sets), raise_on_stop=False)
        out[key] = summary(r)
    return out


def summary(r: object) -> dict[str, object]:
    """The parts of a run's result that both engines report."""
    return {"metrics": dict(r.metrics), "counts": dict(r.counts),  # type: ignore[attr-defined]
            "stop_reason": r.stop_reason,  # type: ignore[attr-defined]
            "completed": r.completed, "t_stop": r.t_stop}  # type: ignore[attr-defined]


def same(a: float, b: float) -> bool:
    """Equal to 1e-9 relative (the engines agree bit for bit here; other machines' libm may
    not), NaN equal to NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return a == b or abs(a - b) <= 1e-9 * max(abs(a), abs(b)) + 1e-15


def differences(got: dict[str, object], want: dict[str, object]) -> list[str]:
    """Where two summaries differ (empty: the same run)."""
    out = []
    for k in ("counts", "stop_reason", "completed"):
        if got[k] != want[k]:
            out.append(f"{k}: {got[k]!r} != {want[k]!r}")
    if not same(float(got["t_stop"]), float(want["t_stop"])):  # type: ignore[arg-type]
        out.append(f"t_stop: {got['t_stop']!r} != {want['t_stop']!r}")
    gm, wm = got["metrics"], want["metrics"]
    assert isinstance(gm, dict) and isinstance(wm, dict)
    if gm.keys() != wm.keys():
        out.append(f"metric keys: {sorted(gm)} != {sorted(wm)}")
    out += [f"{m}: {gm[m]!r} != {wm[m]!r}" for m in wm if m in gm and not same(gm[m], wm[m])]
    return out


def load() -> dict[str, dict[str, object]]:
    data: dict[str, dict[str, object]] = json.loads(GOLDEN.read_text(encoding="utf-8"))
    return data


def main() -> int:
    from twmr_mj import scenario
    from twmr_mj.lockstep import run_batch

    scalar = runs()
    batch = run_batch([scenario.load(n, s) for n, s in CASES.values()], nsim=64)
    bad = {k: d for k, b in zip(CASES, batch, strict=True)
           if (d := differences(summary(b), scalar[k]))}
    if bad:
        print(f"the engines disagree, nothing written: {bad}", file=sys.stderr)
        return 1
    GOLDEN.write_text(json.dumps(scalar, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"wrote {GOLDEN} ({len(scalar)} runs)")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    raise SystemExit(main())
