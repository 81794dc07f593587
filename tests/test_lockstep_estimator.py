"""Batched EKF, metrics and noise streams against their scalar twins: bit for bit."""

from __future__ import annotations

import math

import numpy as np

from twmr_mj import scenario
from twmr_mj.estimator import EKF
from twmr_mj.lockstep.estimator import BatchedEKF
from twmr_mj.lockstep.metrics import BatchedMetrics
from twmr_mj.lockstep.streams import StepStreams
from twmr_mj.loop import MeasurementStream
from twmr_mj.metrics import MetricsAccumulator

N = 32
DT = 0.001


def _ekf_pair(rng: np.random.Generator, reacquire: int):  # type: ignore[no-untyped-def]
    sv, sw = rng.uniform(0.0, 0.1, (2, N))
    sx, sy, st = rng.uniform(1e-3, 0.05, (3, N))
    x0 = rng.uniform(-1, 1, (N, 3))
    gate = [None if i % 4 == 0 else float(g) for i, g in enumerate(rng.uniform(1, 20, N))]
    batched = BatchedEKF(sv, sw, sx, sy, st, x0, gate, DT, [reacquire] * N)
    kw = {"reacquire_after": reacquire} if reacquire else {}
    scalars = [EKF(sv[i], sw[i], sx[i], sy[i], st[i], x0=tuple(x0[i]), gate=gate[i], **kw)
               for i in range(N)]
    return batched, scalars


def _state(f: EKF) -> list[float]:
    p = f.covariance
    return [*f.state, p[0, 0], p[0, 1], p[0, 2], p[1, 1], p[1, 2], p[2, 2]]


def _bstate(b: BatchedEKF, i: int) -> list[float]:
    return [float(a[i]) for a in (b.x, b.y, b.th, b.p00, b.p01, b.p02, b.p11, b.p12, b.p22)]


def test_ekf_predict_update_gate_match_scalar() -> None:
    rng = np.random.default_rng(0)
    for reacquire in (0, 3):
        batched, scalars = _ekf_pair(rng, reacquire)
        for step in range(400):
            v, w = rng.uniform(-2, 2, (2, N))
            batched.predict(v, w)
            for i, f in enumerate(scalars):
                f.predict(float(v[i]), float(w[i]), DT)
            if step % 7 == 0:
                have = rng.random(N) < 0.8
                # some far outliers so the gate rejects (and reacquires) now and then
                z = np.array([batched.x, batched.y, batched.th]) + rng.normal(0, 0.02, (3, N))
                z[:, rng.random(N) < 0.3] += 1.0
                fused = batched.update(z[0], z[1], z[2] + 6.0, have)
                for i, f in enumerate(scalars):
                    if have[i]:
                        assert f.update(float(z[0, i]), float(z[1, i]),
                                        float(z[2, i] + 6.0)) == bool(fused[i])
            for i, f in enumerate(scalars):
                assert _bstate(batched, i) == _state(f), (step, i)
        assert batched.n_updates.tolist() == [f.n_updates for f in scalars]
        assert batched.n_rejected.tolist() == [f.n_rejected for f in scalars]
        assert batched.n_predict_only.tolist() == [f.n_predict_only for f in scalars]
        assert batched.n_reacquired.tolist() == [f.n_reacquired for f in scalars]
        assert batched.n_rejected.sum() > 0


def test_metrics_match_scalar_with_stops() -> None:
    rng = np.random.default_rng(1)
    block, steps = 50, 230
    steady = [0.05 + 0.01 * i for i in range(N)]
    batched = BatchedMetrics(DT, steady, block)
    scalars = [MetricsAccumulator(DT, steady_from=s) for s in steady]
    stop_at = rng.integers(10, steps + 50, N)  # some stop mid-block, some never
    for k0 in range(0, steps, block):
        rows = min(block, steps - k0)
        for j in range(rows):
            k = k0 + j
            x, y, th, xr, yr, thr, tr, tl = rng.normal(0, 1, (8, N))
            x *= 0.02 * (1 + math.sin(k / 20))  # cross the 1 and 2 cm bands both ways
            y *= 0.01
            thr *= 10
            sat = rng.random(N) < 0.1
            batched.e[j] = [math.hypot(a - b, c - d) for a, b, c, d in zip(x, xr * 0, y,
                                                                         yr * 0, strict=True)]
            batched.heading[j] = thr - th
            batched.tau_r[j], batched.tau_l[j], batched.sat[j] = tr, tl, sat
            for i, m in enumerate(scalars):
                if k < stop_at[i]:
                    m.update(k * DT, float(x[i]), float(y[i]), float(th[i]), 0.0, 0.0,
                             float(thr[i]), float(tr[i]), float(tl[i]), bool(sat[i]))
        valid = np.clip(stop_at - k0, 0, rows)
        batched.flush(k0, rows, valid)
    for i, m in enumerate(scalars):
        want, got = m.result(), batched.result(i)
        assert want.keys() == got.keys()
        for key in want:
            assert (want[key] == got[key]) or (math.isnan(want[key]) and math.isnan(got[key])), \
                (i, key, want[key], got[key])


def test_streams_match_measurement_stream() -> None:
    scs = [scenario.load("circle", [f"seed={s}", "sensors.encoder_noise_std=0.01",
                                    "faults.dropout_probability=0.2",
                                    "faults.outlier_probability=0.1", "faults.outlier_size=0.5",
                                    f"sensors.pose_rate={r}"])
           for s, r in ((0, 100.0), (1, 1000.0), (2, 30.0))]
    every = [max(1, round(1.0 / (sc.pose_rate * sc.control_dt))) for sc in scs]
    st = StepStreams(scs, every, block=700)
    ref = [MeasurementStream(sc, m) for sc, m in zip(scs, every, strict=True)]
    for k0 in range(0, 2100, 700):
        st.fill(k0, 700)
        for j in range(700):
            k = k0 + j
            for i, ms in enumerate(ref):
                en = ms.encoder_noise(k)
                assert [st.enc[0][j, i], st.enc[1][j, i]] == en
                due = k % every[i] == 0
                assert st.scheduled[j, i] == due
                if not due:
                    assert not st.arrived[j, i] and not st.outlier[j, i]
                    assert [st.noise[c][j, i] for c in range(3)] == [0.0, 0.0, 0.0]
                if due:
                    row = ms.next()
                    assert st.arrived[j, i] == (row is not None)
                    if row is None:  # a lost measurement is no outlier and has no noise
                        assert not st.outlier[j, i]
                        assert [st.noise[c][j, i] for c in range(3)] == [0.0, 0.0, 0.0]
                    if row is not None:
                        assert [st.noise[c][j, i] for c in range(3)] == list(row[:3])
                        assert st.outlier[j, i] == bool(row[3])
    assert st.outlier.any() and not st.arrived.all()


def test_take_and_encoder_block_are_next_and_encoder_noise_in_turn() -> None:
    """MeasurementStream.take(n) / encoder_block(k0, n) (the batch engine's block reads) give
    the numbers n calls of next() / encoder_noise(k) give, across the 1000-row draw blocks."""
    sc = scenario.load("circle", ["seed=4", "sensors.encoder_noise_std=0.01",
                                  "faults.dropout_start=1.5", "faults.dropout_end=2.5",
                                  "faults.dropout_probability=0.3",
                                  "faults.outlier_probability=0.2", "faults.outlier_size=0.5"])
    a, b = MeasurementStream(sc, 1), MeasurementStream(sc, 1)
    lost_seen = hit_seen = 0
    k = 0
    for n in (1, 998, 3, 1500, 700, 1):  # crossing the blocks at 1000, 2000, 3000
        noise, lost, hit = a.take(n)
        enc = a.encoder_block(k, n)
        for j in range(n):
            row = b.next()
            assert bool(lost[j]) == (row is None)
            if row is not None:
                assert list(noise[j]) == list(row[:3]) and bool(hit[j]) == bool(row[3])
            assert list(enc[j]) == b.encoder_noise(k + j)
        lost_seen += int(lost.sum())
        hit_seen += int((hit & ~lost).sum())
        k += n
    assert lost_seen > 0 and hit_seen > 0
    assert a.next() == b.next()  # the two still agree after the block reads
