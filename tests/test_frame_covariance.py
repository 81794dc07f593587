"""The EKF entries a recorder's frame carries (issue 18: ``EKF.covariance_terms``, read every
control step instead of building the 3x3 array): the same numbers as ``EKF.covariance``, in
the frame's order (p_xx, p_xy, p_yy, p_thth), and what the loop's last frame holds."""

from __future__ import annotations

import numpy as np

from twmr_mj import loop, scenario
from twmr_mj.estimator import EKF
from twmr_mj.frames import FRAME_INDEX, TraceRecorder


def test_covariance_terms_are_the_covariances_entries() -> None:
    rng = np.random.default_rng(18)
    ekf = EKF(0.05, 0.1, 0.02, 0.03, 0.04, x0=(0.1, -0.2, 0.3))
    for k in range(200):
        ekf.predict(*rng.normal(0.5, 0.2, 2), 0.001)
        if k % 7 == 0:
            ekf.update(*rng.normal(0.0, 0.05, 3))
        p = ekf.covariance
        assert ekf.covariance_terms() == (p[0, 0], p[0, 1], p[1, 1], p[2, 2])
    assert len(set(ekf.covariance_terms())) == 4  # four different numbers: order matters


def test_the_loops_frames_carry_them() -> None:
    sc = scenario.load("spiral", ["duration=0.3"])
    trace = TraceRecorder(None)
    pipe = loop.build(sc, recorders=[trace])
    trace.open(sc, pipe.plant)  # type: ignore[arg-type]
    loop.steps(pipe)
    last = trace.rows[-1]
    p = pipe.ekf.covariance  # the last frame is built after the last predict / update
    got = tuple(last[FRAME_INDEX[f]] for f in ("p_xx", "p_xy", "p_yy", "p_thth"))
    assert got == (p[0, 0], p[0, 1], p[1, 1], p[2, 2])
