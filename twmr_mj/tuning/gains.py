"""Gain vectors with bounds (what PSO searches) and gains files (TOML, what a scenario names).

A controller's gain vector is the outer loop's backstepping gains (eq 4.18) followed by its
own inner loop's gains (BSMC eq 4.23-4.33, BFSMC eq 4.42). The thesis's PSO (Appendix A.1)
searches 9 gains between

    lb = [55 35 0.0001 0.2 0.13 0.12 0.11 0.1 0.4],  ub = [70 60 20 5 10 8 20 3 8]

without saying which gain each is. Read here as (thesis index: gain)::

    1-3  backstepping k1, k2, k3        (first in the controller, widest ranges)
    4-5  beta_v, beta_w                 (the two sliding surfaces)
    6-9  the switching terms: BSMC k_v, k_w, alpha (9 unused); BFSMC k_s, k_sdot (input
         scaling, one pair of bounds for both channels), k_u_v, k_u_w (output scaling)

Bounds used, in the gains' units (s, the surface e_c + beta int e_c, is in m/s on the v
channel and rad/s on the w channel)::

    gain             unit          thesis    used       why changed
    k1               1/s           55-70     0.5-20     (a)
    k2               1/m^2         35-60     1-60       (a); k2 = 1 costs 7x the ITAE of
                                                        k2 = 10 (circle, other gains hand-set)
    k3               1/m           1e-4-20   0.1-20     k3 = 0.4 costs 9x the ITAE of k3 = 4;
                                                        below that the heading hardly converges
    beta_v           1/s           0.2-5     0.2-50     (b)
    beta_w           1/s           0.13-10   0.13-50    (b)
    BSMC k_v         m/s^2         0.12-8    0.12-8     kept (the wheels give <= 5.6 m/s^2)
    BSMC k_w         rad/s^2       0.11-20   0.11-20    kept
    BSMC alpha       m/s, rad/s    0.1-3     0.01-3     hand-set 0.05 lies below
    BFSMC k_s_v      1/(m/s)       0.12-8    0.12-100   (c)
    BFSMC k_sdot_v   1/(m/s^2)     0.11-20   1e-4-0.1   (d)
    BFSMC k_u_v      m/s^2         0.1-3     0.1-6      hand-set 3 is the thesis's ub
    BFSMC k_s_w      1/(rad/s)     0.12-8    0.12-100   (c)
    BFSMC k_sdot_w   1/(rad/s^2)   0.11-20   1e-4-0.08  (d)
    BFSMC k_u_w      rad/s^2       0.4-8     0.4-8      kept

(a) v_c = v_r cos(theta_e) + k1 x_e: k1 = 55 asks 5.5 m/s for a 0.1 m error (the motors' no-load
    speed is 2.57 m/s) and feeds 55x the 2 mm pose noise into v_c; ITAE is flat above k1 ~ 3
    (circle: 0.38 at 9, 0.39 at 90).
    k2's ub is the thesis's 60: on this plant (2.1 N m per wheel, I = 5 kg m^2, so at most
    2.2 rad/s^2 of yaw acceleration) k2 = 30 with the hand-set k3 = 4 saturates the yaw channel
    for 1.3 s of a circle and k2 = 100 for 4-6 s (ITAE x13); with a larger k3 the tunes in
    ``scenarios/tuned`` still ended at or near 60, so the optimum may lie above it.
(b) our hand-set 10 lies above the thesis's ub; at 1 kHz 1/beta can go down to 20 ms.
(c) near 0 the fuzzy term is 1.5 k_u k_s s, the part of BSMC's k/alpha (= 40 hand-set), so the
    hand-set k_s = 10 lies above the thesis's ub; 1.5 k_u k_s dt < 2 keeps the discrete surface
    from overshooting zero, which holds up to k_u k_s = 1333 (here at most 800).
(d) with s_dot from the previous step, 1.5 k_u k_sdot < 1 is needed or s_dot alternates sign every
    step (``fuzzy.FuzzySlidingTerm``): with k_u <= 6 and 8 that is k_sdot < 0.11 and 0.083. The
    thesis's 0.11-20 would chatter everywhere.

The adaptive loops (``absmc`` / ``abfsmc``, ``controllers.adaptive``, Plestan et al. 2010)
search their base loop's vector (K0 = the base's switching gains) followed by the law's own
four, in the adaptive table ``[gains.absmc]`` / ``[gains.abfsmc]`` (d = 8 + 4 = 12 for absmc,
11 + 4 = 15 for abfsmc; behind the study's shared outer loop 9 and 12)::

    gain      unit            bounds      why
    gamma_v   1/m             0.1-200     dK/dt = gamma K0 |s|: at |s| = 0.05 m/s, gamma = 0.1
                                          moves K by 0.5 % of K0 per second (a fixed gain in a
                                          30 s run), 200 by 10 K0 per second (the k_max
                                          ceiling in 0.3 s); 0 (fixed) is the base loop itself
    gamma_w   1/rad           0.1-200     the same on the w channel
    eps_v     m/s             0.001-0.3   the band inside which K decays: 1 mm/s is below the
                                          surface's noise (K then only grows), 0.3 m/s is 10x
                                          the hand-set BSMC alpha 0.05 (K then only decays
                                          to its floor)
    eps_w     rad/s           0.001-0.3   the same on the w channel

k_min_ratio and k_max_ratio (0.25, 4) stay at the scenario's values: they are the projection's
safety bounds, not performance gains.

Every gain is positive and the ranges span one to three decades, so PSO searches log10 of
each gain (:meth:`GainVector.to_search`); the bounds are still given in the gains' own units.

A gains file::

    [tuning]                 # optional: how the gains were found (written by ``tune``)
    controller = "bfsmc"
    ...
    [gains.backstepping]
    k1 = 3.2
    k2 = 11.0
    k3 = 4.1
    [gains.bfsmc]
    beta_v = 9.5
    ...

holds any of the scenario's ``[gains.*]`` tables (checked with the scenario's own rules).
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from twmr_mj import atomic
from twmr_mj import scenario as scenario_mod
from twmr_mj.scenario import ScenarioError

__all__ = [
    "DIGEST_KEY",
    "GAIN_VECTORS",
    "GainError",
    "GainSpec",
    "GainVector",
    "GainsFile",
    "apply_gains",
    "gain_vector",
    "gains_digest",
    "load_gains",
    "save_gains",
]

FloatArray = NDArray[np.float64]


class GainError(ValueError):
    """A gain vector, bound or gains file that cannot be used: one line."""


@dataclass(frozen=True)
class GainSpec:
    """One entry of a gain vector.

    Attributes:
        table: the scenario's gains table (``backstepping``, ``bsmc``, ``bfsmc``, ``absmc``,
            ``abfsmc``).
        name: the key in that table.
        lb, ub: search bounds, in the gain's unit (0 < lb < ub).
        unit: the gain's unit.
        thesis: which of the thesis's 9 bounds it comes from (``"3: 0.0001-20"``).
    """

    table: str
    name: str
    lb: float
    ub: float
    unit: str
    thesis: str

    @property
    def key(self) -> str:
        """``table.name``, e.g. ``backstepping.k1``."""
        return f"{self.table}.{self.name}"


def _outer() -> tuple[GainSpec, ...]:
    """The backstepping gains (eq 4.18), first in both vectors."""
    return (
        GainSpec("backstepping", "k1", 0.5, 20.0, "1/s", "1: 55-70"),
        GainSpec("backstepping", "k2", 1.0, 60.0, "1/m^2", "2: 35-60"),
        GainSpec("backstepping", "k3", 0.1, 20.0, "1/m", "3: 0.0001-20"),
    )


@dataclass(frozen=True)
class GainVector:
    """A controller's gain vector: names, units and bounds, and conversions.

    Attributes:
        controller: ``bsmc``, ``bfsmc``, ``absmc`` or ``abfsmc``.
        specs: the entries, in order.
    """

    controller: str
    specs: tuple[GainSpec, ...]

    def __post_init__(self) -> None:
        for s in self.specs:
            if not (math.isfinite(s.lb) and math.isfinite(s.ub) and s.lb > 0):
                raise GainError(f"bounds: {s.key}: expected finite bounds > 0 (gains are "
                                f"positive), got {s.lb:g}:{s.ub:g}")
            if not s.lb < s.ub:
                raise GainError(f"bounds: {s.key}: lb = {s.lb:g} is not below ub = {s.ub:g}")

    def __len__(self) -> int:
        return len(self.specs)

    @property
    def keys(self) -> tuple[str, ...]:
        """``table.name`` of each entry."""
        return tuple(s.key for s in self.specs)

    @property
    def lb(self) -> FloatArray:
        return np.array([s.lb for s in self.specs])

    @property
    def ub(self) -> FloatArray:
        return np.array([s.ub for s in self.specs])

    def index(self, name: str) -> int:
        """Position of a gain given as ``table.name`` or, if unambiguous, ``name``."""
        for i, s in enumerate(self.specs):
            if name == s.key:
                return i
        hits = [i for i, s in enumerate(self.specs) if s.name == name]
        if len(hits) == 1:
            return hits[0]
        raise GainError(f"{name}: not a gain of {self.controller}; expected one of "
                        f"{', '.join(self.keys)}")

    def with_bounds(self, lb: Sequence[float] | None = None, ub: Sequence[float] | None = None,
                    bounds: Mapping[str, tuple[float, float]] | None = None) -> GainVector:
        """A copy with new bounds: full vectors ``lb``/``ub`` and/or per-gain ``bounds``.

        Raises:
            GainError: a vector of the wrong length, an unknown gain, lb >= ub or lb <= 0.
        """
        specs = list(self.specs)
        for label, vec in (("lb", lb), ("ub", ub)):
            if vec is None:
                continue
            if len(vec) != len(specs):
                raise GainError(f"--{label}: {self.controller} has {len(specs)} gains "
                                f"({', '.join(self.keys)}), got {len(vec)} values")
            specs = [replace(s, lb=float(v)) if label == "lb" else replace(s, ub=float(v))
                     for s, v in zip(specs, vec, strict=True)]
        for name, (lo, hi) in (bounds or {}).items():
            i = self.index(name)
            specs[i] = replace(specs[i], lb=float(lo), ub=float(hi))
        return GainVector(self.controller, tuple(specs))

    def check(self, x: ArrayLike) -> FloatArray:
        """``x`` as a float vector of this length (GainError otherwise)."""
        a = np.array(x, dtype=np.float64, ndmin=1)
        if a.ndim != 1 or a.size != len(self.specs):
            raise GainError(f"gain vector: {self.controller} has {len(self.specs)} gains "
                            f"({', '.join(self.keys)}), got {a.size} values")
        if not np.all(np.isfinite(a)) or np.any(a <= 0):
            raise GainError(f"gain vector: expected finite gains > 0, got {a.tolist()}")
        return a

    def to_gains(self, x: ArrayLike) -> dict[str, dict[str, float]]:
        """The nested gains tables (``{"backstepping": {...}, "bfsmc": {...}}``) of ``x``."""
        a = self.check(x)
        out: dict[str, dict[str, float]] = {}
        for s, v in zip(self.specs, a.tolist(), strict=True):
            out.setdefault(s.table, {})[s.name] = float(v)
        return out

    def from_gains(self, gains: Mapping[str, Mapping[str, float]]) -> FloatArray:
        """The vector of a nested gains mapping (e.g. a scenario's ``gains``)."""
        try:
            return self.check([gains[s.table][s.name] for s in self.specs])
        except KeyError as exc:
            raise GainError(f"gains: missing {exc.args[0]!r} for {self.controller}") from None

    def to_search(self, x: ArrayLike) -> FloatArray:
        """Search coordinates (log10 of each gain)."""
        out: FloatArray = np.log10(self.check(x))
        return out

    def from_search(self, z: ArrayLike) -> FloatArray:
        """Gains from search coordinates (rows or one vector)."""
        out: FloatArray = 10.0 ** np.asarray(z, dtype=np.float64)
        return out

    @property
    def search_lb(self) -> FloatArray:
        out: FloatArray = np.log10(self.lb)
        return out

    @property
    def search_ub(self) -> FloatArray:
        out: FloatArray = np.log10(self.ub)
        return out

    def table(self) -> str:
        """A plain-text table of the vector (index, gain, unit, bounds, thesis bound)."""
        lines = [f"{'#':>2}  {'gain':<22} {'unit':<12} {'lb':>8} {'ub':>8}  thesis (index: lb-ub)"]
        for i, s in enumerate(self.specs, 1):
            lines.append(f"{i:>2}  {s.key:<22} {s.unit:<12} {s.lb:>8g} {s.ub:>8g}  {s.thesis}")
        return "\n".join(lines)


GAIN_VECTORS: dict[str, GainVector] = {
    "bsmc": GainVector("bsmc", (
        *_outer(),
        GainSpec("bsmc", "beta_v", 0.2, 50.0, "1/s", "4: 0.2-5"),
        GainSpec("bsmc", "beta_w", 0.13, 50.0, "1/s", "5: 0.13-10"),
        GainSpec("bsmc", "k_v", 0.12, 8.0, "m/s^2", "6: 0.12-8"),
        GainSpec("bsmc", "k_w", 0.11, 20.0, "rad/s^2", "7: 0.11-20"),
        GainSpec("bsmc", "alpha", 0.01, 3.0, "m/s, rad/s", "8: 0.1-3"),
    )),
    "bfsmc": GainVector("bfsmc", (
        *_outer(),
        GainSpec("bfsmc", "beta_v", 0.2, 50.0, "1/s", "4: 0.2-5"),
        GainSpec("bfsmc", "beta_w", 0.13, 50.0, "1/s", "5: 0.13-10"),
        GainSpec("bfsmc", "k_s_v", 0.12, 100.0, "1/(m/s)", "6: 0.12-8"),
        GainSpec("bfsmc", "k_sdot_v", 1e-4, 0.1, "1/(m/s^2)", "7: 0.11-20"),
        GainSpec("bfsmc", "k_u_v", 0.1, 6.0, "m/s^2", "8: 0.1-3"),
        GainSpec("bfsmc", "k_s_w", 0.12, 100.0, "1/(rad/s)", "6: 0.12-8"),
        GainSpec("bfsmc", "k_sdot_w", 1e-4, 0.08, "1/(rad/s^2)", "7: 0.11-20"),
        GainSpec("bfsmc", "k_u_w", 0.4, 8.0, "rad/s^2", "9: 0.4-8"),
    )),
}


def _adaptive_vector(name: str, base: str) -> GainVector:
    """The base loop's vector followed by the adaptation law's four gains (module docstring)."""
    law = (
        GainSpec(name, "gamma_v", 0.1, 200.0, "1/m", "-"),
        GainSpec(name, "gamma_w", 0.1, 200.0, "1/rad", "-"),
        GainSpec(name, "eps_v", 1e-3, 0.3, "m/s", "-"),
        GainSpec(name, "eps_w", 1e-3, 0.3, "rad/s", "-"),
    )
    return GainVector(name, (*GAIN_VECTORS[base].specs, *law))


GAIN_VECTORS["absmc"] = _adaptive_vector("absmc", "bsmc")
GAIN_VECTORS["abfsmc"] = _adaptive_vector("abfsmc", "bfsmc")
"""The gain vector of each tunable controller (module docstring for the choices)."""


def gain_vector(controller: str) -> GainVector:
    """The gain vector of ``bsmc``, ``bfsmc``, ``absmc`` or ``abfsmc``."""
    try:
        return GAIN_VECTORS[controller]
    except KeyError:
        raise GainError(f"controller {controller!r}: no gain vector; expected one of "
                        f"{', '.join(GAIN_VECTORS)}") from None


def parse_bound(item: str) -> tuple[str, tuple[float, float]]:
    """``NAME=LB:UB`` -> (name, (lb, ub)); GainError if malformed."""
    name, sep, rest = item.partition("=")
    lo_s, sep2, hi_s = rest.partition(":")
    if not (sep and sep2 and name.strip()):
        raise GainError(f"--bound {item}: expected NAME=LB:UB (e.g. k1=0.5:20)")
    try:
        return name.strip(), (float(lo_s), float(hi_s))
    except ValueError:
        raise GainError(f"--bound {item}: expected numbers, e.g. k1=0.5:20") from None


def parse_vector(text: str, label: str) -> list[float]:
    """``"1, 2, 3"`` or ``"[1 2 3]"`` -> [1.0, 2.0, 3.0]; GainError if not numbers."""
    parts = text.replace("[", " ").replace("]", " ").replace(",", " ").split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise GainError(f"--{label} {text}: expected numbers separated by commas") from None
    if not values:
        raise GainError(f"--{label}: expected at least one number")
    return values


# ---- gains files ---------------------------------------------------------------------------
@dataclass(frozen=True)
class GainsFile:
    """A loaded gains file.

    Attributes:
        path: where it was read from.
        gains: its ``[gains.*]`` tables (validated).
        tuning: its ``[tuning]`` table (how it was found), possibly empty.
    """

    path: Path
    gains: dict[str, dict[str, float]]
    tuning: dict[str, Any]

    @property
    def controller(self) -> str | None:
        """The inner loop the file is for: ``tuning.controller``, else the one inner table."""
        c = self.tuning.get("controller")
        if isinstance(c, str):
            return c
        inner = [t for t in self.gains if t != "backstepping"]
        return inner[0] if len(inner) == 1 else None


def load_gains(path: str | Path) -> GainsFile:
    """Read and validate a gains file.

    Raises:
        ScenarioError: unreadable, not TOML, unknown table or key, or a bad value (one line
            naming the file and key, as for scenario files).
    """
    p = Path(path)
    where = str(p)
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"{where}: no such gains file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{where}: cannot read: {exc}") from None
    unknown = [k for k in raw if k not in ("gains", "tuning")]
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r}; expected gains, tuning")
    gains = raw.get("gains", {})
    tuning = raw.get("tuning", {})
    if not isinstance(gains, dict) or not gains:
        raise ScenarioError(f"{where}: expected at least one [gains.<table>] table")
    if not isinstance(tuning, dict):
        raise ScenarioError(f"{where}: key 'tuning': expected a table")
    # the scenario's own rules check every table and value
    data = copy.deepcopy(scenario_mod.DEFAULTS)
    for table, values in gains.items():
        if not isinstance(values, dict):
            raise ScenarioError(f"{where}: key 'gains.{table}': expected a table")
        if table in data["gains"]:
            data["gains"][table].update(values)
        else:
            data["gains"][table] = values
    scenario_mod.from_dict(data, where)
    values = {t: {k: float(v) for k, v in vals.items()} for t, vals in gains.items()}
    recorded = tuning.get(DIGEST_KEY)
    if recorded is not None and recorded != gains_digest(values):
        raise ScenarioError(f"{where}: the gains do not match tuning.{DIGEST_KEY}, written with "
                            "them by `twmr-mj tune` (the file is damaged or cut off, or was "
                            f"edited: delete the {DIGEST_KEY} line to use edited gains)")
    return GainsFile(p, values, dict(tuning))


DIGEST_KEY = "gains_sha256"
"""The key of a gains file's ``[tuning]`` table holding :func:`gains_digest` of its gains."""


def gains_digest(gains: Mapping[str, Mapping[str, float]]) -> str:
    """sha256 of the gains (canonical JSON of the floats), to find a damaged gains file."""
    import hashlib
    import json

    canon = {t: {k: float(v) for k, v in vals.items()} for t, vals in gains.items()}
    return hashlib.sha256(json.dumps(canon, sort_keys=True).encode()).hexdigest()


def _toml_key(k: str) -> str:
    """A bare key if it may be one, else a quoted key (``"backstepping.k1"``)."""
    if k and all(ch.isascii() and (ch.isalnum() or ch in "_-") for ch in k):
        return k
    return _toml_value(k)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else
                                                 ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def dumps_gains(gains: Mapping[str, Mapping[str, float]],
                tuning: Mapping[str, Any] | None = None, comment: Iterable[str] = ()) -> str:
    """A gains file's text (floats written with repr: they read back bit for bit).

    Written by hand rather than with tomli-w: tomli-w has no comments (the header says where
    the gains came from) and breaks arrays longer than 100 characters one element per line,
    so the committed files in ``scenarios/tuned/`` would not come out byte for byte again
    (checked with tomli-w 1.2.0: every one differs, in ``cost_averaged_over``)."""
    lines = [f"# {c}" if c else "#" for c in comment]
    if tuning:
        lines += ["", "[tuning]"]
        nested = {k: v for k, v in tuning.items() if isinstance(v, Mapping)}
        for k, v in tuning.items():
            if not isinstance(v, Mapping):
                lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, sub in nested.items():
            lines += ["", f"[tuning.{k}]"]
            lines += [f"{_toml_key(kk)} = {_toml_value(vv)}" for kk, vv in sub.items()]
    for table, values in gains.items():
        lines += ["", f"[gains.{table}]"]
        lines += [f"{k} = {_toml_value(float(v))}" for k, v in values.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def save_gains(path: str | Path, gains: Mapping[str, Mapping[str, float]],
               tuning: Mapping[str, Any] | None = None, comment: Iterable[str] = ()) -> Path:
    """Write a gains file atomically (a temporary file renamed over ``path``)."""
    return atomic.write_text(path, dumps_gains(gains, tuning, comment))


def apply_gains(data: Mapping[str, Any], gains: Mapping[str, Mapping[str, float]]
                ) -> dict[str, Any]:
    """A copy of a scenario dict (``Scenario.as_dict()`` layout) with gains tables merged in."""
    out = copy.deepcopy(dict(data))
    tables = out.setdefault("gains", {})
    for table, values in gains.items():
        tables.setdefault(table, {}).update({k: float(v) for k, v in values.items()})
    return out
