"""Performance indices of section 5.4 and Appendix C, accumulated online.

With the position error e = sqrt((x - x_r)^2 + (y - y_r)^2) (Appendix C):

=================  =========================================  ===========
key                definition                                 unit
=================  =========================================  ===========
itae               ITAE = int_0^T t |e| dt (Appendix C)       m s^2
iae                IAE = int_0^T |e| dt (Appendix C)          m s
ise                ISE = int_0^T e^2 dt (Appendix C)          m^2 s
mse                MSE = ISE / T (eq 5.2)                     m^2
heading_iae        int_0^T |wrap(theta_r - theta)| dt         rad s
max_error          max_k e_k                                  m
effort             int_0^T (tau_R^2 + tau_L^2) dt             N^2 m^2 s
chattering         sum_k (|tau_R,k - tau_R,k-1| +             N m / s
                   |tau_L,k - tau_L,k-1|) / T
saturation_time    time with the actuator saturated           s
duration           T = N dt                                   s
settle_time_2cm    reaching phase: the time after which e     s
                   stays <= 2 cm to the end (0 if it never
                   leaves; nan if the last sample is outside)
settle_time_1cm    the same for a 1 cm band                   s
reach_iae          IAE up to settle_time_2cm (nan if never    m s
                   settled)
overshoot          peak e from the first entry into the       m
                   2 cm band on (nan if it never enters;
                   from zero offset: the run's peak)
ss_iae             steady state: int_{T_s}^T |e| dt           m s
ss_rms             sqrt(mean e^2) over t >= T_s               m
ss_max             max e over t >= T_s                        m
ss_chattering      the chattering index over t >= T_s: the    N m / s
                   variation between samples in the window
                   over the window's length
=================  =========================================  ===========

The steady-state window starts at ``steady_from`` = T_s (the loop passes half the scenario's
duration, so it is the second half of the run); without it the ss_* keys are nan. With no
sample in the window (a run that stopped before T_s) they are nan too. The 2 cm and 1 cm bands
(``SETTLE_BANDS``) are the issue's reaching criteria: a position error of 1-2 cm is what a
motion-capture pose sensor at this noise level tells apart from steady tracking.

Quadrature: the left-rectangle rule on the control grid. The loop calls ``update`` once per
control step k = 0, 1, ..., N-1 with t_k = k dt taken from its integer step counter (not from
adding dt), and the sample at t_k stands for [t_k, t_k + dt): int_0^T f dt ~ dt sum_k f(t_k)
with T = N dt. For smooth f the error is -(f(T) - f(0)) dt / 2 + O(dt^2), and for any f it is
at most dt times the total variation of f; the trapezoid rule on the same samples plus f(T)
differs from it by exactly (f(T) - f(0)) dt / 2. Sums are kept un-scaled and multiplied by dt
once in ``result``; the saturation time is an integer step count times dt, so no time drifts.

The chattering index is the total variation of the two wheel torques per second of run; a
square wave of amplitude A and frequency f on one wheel gives 4 A f. The first step has no
predecessor and adds no variation.
"""

from __future__ import annotations

import math

__all__ = ["METRIC_KEYS", "MetricsAccumulator"]

METRIC_KEYS: tuple[str, ...] = (
    "itae",
    "iae",
    "ise",
    "mse",
    "heading_iae",
    "max_error",
    "effort",
    "chattering",
    "saturation_time",
    "duration",
    "settle_time_2cm",
    "settle_time_1cm",
    "reach_iae",
    "overshoot",
    "ss_iae",
    "ss_rms",
    "ss_max",
    "ss_chattering",
)
"""The keys of ``MetricsAccumulator.result()``, in order."""


_TAU = 2.0 * math.pi
SETTLE_BANDS: tuple[float, float] = (0.02, 0.01)
"""The reaching-phase bands [m]: settle_time_2cm, settle_time_1cm."""


class MetricsAccumulator:
    """Online ITAE, IAE, ISE, MSE, heading IAE, max error, effort, chattering, saturation.

    One ``update`` per control step (scalar ``math``, about 1 us); ``result`` at any time gives
    the indices of the steps seen so far.

    Args:
        dt: control period [s] > 0, the quadrature step.
        steady_from: start of the steady-state window T_s [s] (the sample at t_k belongs to
            it when k >= round(T_s / dt)); None: no steady-state indices (nan).

    Raises:
        ValueError: dt is not a finite number > 0, or steady_from is negative or not finite.
    """

    __slots__ = (
        "_entered2",
        "_first",
        "_iae_out2",
        "_k_ss",
        "_last_out1",
        "_last_out2",
        "_max_e",
        "_n",
        "_n_sat",
        "_peak2",
        "_prev_l",
        "_prev_r",
        "_ss_max",
        "_ss_n",
        "_ss_sum_e",
        "_ss_sum_e2",
        "_ss_tv",
        "_sum_e",
        "_sum_e2",
        "_sum_heading",
        "_sum_tau2",
        "_sum_te",
        "_tv",
        "dt",
    )

    def __init__(self, dt: float, steady_from: float | None = None) -> None:
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (
            math.isfinite(dt) and dt > 0
        ):
            raise ValueError(f"MetricsAccumulator.dt = {dt!r}: expected a finite number > 0 [s]")
        self.dt = float(dt)
        if steady_from is None:
            self._k_ss = -1
        elif (isinstance(steady_from, bool) or not isinstance(steady_from, (int, float))
              or not (math.isfinite(steady_from) and steady_from >= 0)):
            raise ValueError(f"MetricsAccumulator.steady_from = {steady_from!r}: expected a "
                             "finite number >= 0 [s] or None")
        else:
            self._k_ss = round(steady_from / self.dt)
        self.reset()

    def reset(self) -> None:
        """Forget all samples."""
        self._n = 0
        self._n_sat = 0
        self._sum_e = 0.0
        self._sum_te = 0.0
        self._sum_e2 = 0.0
        self._sum_heading = 0.0
        self._sum_tau2 = 0.0
        self._tv = 0.0
        self._max_e = 0.0
        self._prev_r = 0.0
        self._prev_l = 0.0
        self._first = True
        self._last_out2 = -1  # last step with e > 2 cm
        self._last_out1 = -1
        self._iae_out2 = 0.0  # sum of e up to and including _last_out2
        self._entered2 = False
        self._peak2 = 0.0
        self._ss_n = 0
        self._ss_sum_e = 0.0
        self._ss_sum_e2 = 0.0
        self._ss_max = 0.0
        self._ss_tv = 0.0

    @property
    def n_steps(self) -> int:
        """Number of ``update`` calls since construction or ``reset``."""
        return self._n

    @property
    def running(self) -> tuple[float, float, float]:
        """(IAE, effort, total variation of the torques) so far [m s, N^2 m^2 s, N m]: the
        first two as ``result`` gives them, the third is chattering times duration (a
        learning environment's reward is their increase, ``twmr_mj.envs``)."""
        return self._sum_e * self.dt, self._sum_tau2 * self.dt, self._tv

    def update(
        self,
        t: float,
        x: float,
        y: float,
        theta: float,
        x_r: float,
        y_r: float,
        theta_r: float,
        tau_r: float,
        tau_l: float,
        saturated: bool,
    ) -> None:
        """Add the sample of control step k (t = k dt).

        Args:
            t: time of the sample, t_k = k dt [s] (the ITAE weight).
            x, y: robot position [m].
            theta: robot heading [rad] (any branch).
            x_r, y_r: reference position [m].
            theta_r: reference heading [rad] (any branch; the difference is wrapped).
            tau_r, tau_l: right and left wheel torques applied during this step [N m].
            saturated: True if the actuator limited the command during this step.
        """
        e = math.hypot(x - x_r, y - y_r)
        k = self._n
        self._n = k + 1
        self._sum_e += e
        self._sum_te += t * e
        self._sum_e2 += e * e
        if e > self._max_e:
            self._max_e = e
        if e > 0.01:  # SETTLE_BANDS, inline (this runs every control step)
            self._last_out1 = k
            if e > 0.02:
                self._last_out2 = k
                self._iae_out2 = self._sum_e
        if self._entered2:
            if e > self._peak2:
                self._peak2 = e
        elif e <= 0.02:
            self._entered2 = True
            self._peak2 = e
        k_ss = self._k_ss
        if k_ss >= 0 and k >= k_ss:
            self._ss_n += 1
            self._ss_sum_e += e
            self._ss_sum_e2 += e * e
            if e > self._ss_max:
                self._ss_max = e
            if k > k_ss:
                self._ss_tv += abs(tau_r - self._prev_r) + abs(tau_l - self._prev_l)
        # |wrap_angle(a)| written out: the magnitude is the same for -pi and pi, and a Python
        # call costs as much as the rest of this update
        self._sum_heading += abs(math.remainder(theta_r - theta, _TAU))
        self._sum_tau2 += tau_r * tau_r + tau_l * tau_l
        if self._first:
            self._first = False
        else:
            self._tv += abs(tau_r - self._prev_r) + abs(tau_l - self._prev_l)
        self._prev_r = tau_r
        self._prev_l = tau_l
        if saturated:
            self._n_sat += 1

    def result(self) -> dict[str, float]:
        """The indices so far (keys ``METRIC_KEYS``; units in the module docstring).

        With no samples the integrals are 0 and mse and chattering are nan (0/0). A non-finite
        error makes itae, iae, ise, mse and max_error nan or inf.
        """
        dt = self.dt
        n = self._n
        duration = n * dt
        ise = self._sum_e2 * dt
        nan = math.nan
        ss_n = self._ss_n
        bad = math.isnan(self._sum_e)
        return {
            "itae": self._sum_te * dt,
            "iae": self._sum_e * dt,
            "ise": ise,
            "mse": self._sum_e2 / n if n else math.nan,
            "heading_iae": self._sum_heading * dt,
            "max_error": math.nan if math.isnan(self._sum_e) else self._max_e,
            "effort": self._sum_tau2 * dt,
            "chattering": self._tv / duration if n else math.nan,
            "saturation_time": self._n_sat * dt,
            "duration": duration,
            "settle_time_2cm": nan if bad else self._settle(self._last_out2),
            "settle_time_1cm": nan if bad else self._settle(self._last_out1),
            "reach_iae": (nan if bad or (n and self._last_out2 == n - 1)
                          else self._iae_out2 * dt),
            "overshoot": self._peak2 if self._entered2 and not bad else nan,
            "ss_iae": self._ss_sum_e * dt if ss_n else nan,
            "ss_rms": math.sqrt(self._ss_sum_e2 / ss_n) if ss_n else nan,
            "ss_max": self._ss_max if ss_n and not bad else nan,
            "ss_chattering": self._ss_tv / (ss_n * dt) if ss_n else nan,
        }

    def _settle(self, last_out: int) -> float:
        """Time from which e stayed inside the band: 0 if it never left, nan if the last
        sample is outside."""
        if last_out < 0:
            return 0.0
        if last_out == self._n - 1:
            return math.nan
        return (last_out + 1) * self.dt
