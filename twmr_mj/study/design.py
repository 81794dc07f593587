"""The evaluation design: initial offsets (zero plus a Latin hypercube) times noise seeds.

Every draw of a study comes from one ``numpy.random.default_rng(seed)``, in a fixed order:
first the Latin hypercube of the offsets (one permutation and one uniform per dimension),
then the noise seeds of every offset (row by row). So ``--seed`` moves every draw, the same
seed gives the same draws on any machine, and both controllers of an experiment run on the
very same draws (offset and noise seed): the study builds one task per draw and controller
from the one :class:`Design`.

Offsets are the robot's start pose minus the reference's start pose (the scenario's
``[initial_offset]``): x, y in [-0.15, 0.15] m, theta in [-0.3, 0.3] rad (issue 10: position
up to 0.15 m, heading up to 0.3 rad). Offset 0 is always the zero offset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["OFFSET_BOX", "Design", "DesignError", "Draw", "latin_hypercube", "make_design"]

OFFSET_BOX: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = (
    (-0.15, 0.15), (-0.15, 0.15), (-0.3, 0.3))
"""Ranges of the drawn initial offsets: x [m], y [m], theta [rad]."""

SEED_HIGH = 2**31
"""Noise seeds are integers in [0, 2^31)."""


class DesignError(ValueError):
    """Bad design settings (fewer than 2 offsets or seeds, a negative seed): one line."""


@dataclass(frozen=True)
class Draw:
    """One draw: what both controllers of an experiment share.

    Attributes:
        index: the draw's position in the design (offset-major).
        offset_index: its offset (0 = the zero offset): the bootstrap's cluster.
        offset: (x [m], y [m], theta [rad]).
        seed: the run's noise seed (the scenario's ``seed``).
    """

    index: int
    offset_index: int
    offset: tuple[float, float, float]
    seed: int


def latin_hypercube(n: int, dims: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """``n`` points in [0, 1)^dims, one in each of the n strata [i/n, (i+1)/n) per dimension.

    Per dimension: a random permutation of the strata and a uniform position inside each.
    """
    u = np.empty((n, dims))
    for j in range(dims):
        u[:, j] = (rng.permutation(n) + rng.random(n)) / n
    return u


@dataclass(frozen=True)
class Design:
    """Offsets x noise seeds.

    Attributes:
        offsets: (K, 3) array, row 0 the zero offset, rows 1.. the Latin hypercube.
        seeds: (K, S) integer array, the noise seeds of each offset.
        seed: the study seed the design came from.
    """

    offsets: NDArray[np.float64]
    seeds: NDArray[np.int64]
    seed: int

    @property
    def n_offsets(self) -> int:
        """K: offsets including the zero offset."""
        return int(self.offsets.shape[0])

    @property
    def n_seeds(self) -> int:
        """S: noise seeds per offset."""
        return int(self.seeds.shape[1])

    def draws(self) -> list[Draw]:
        """All K x S draws, offset-major."""
        out: list[Draw] = []
        for i in range(self.n_offsets):
            off = (float(self.offsets[i, 0]), float(self.offsets[i, 1]),
                   float(self.offsets[i, 2]))
            for j in range(self.n_seeds):
                out.append(Draw(len(out), i, off, int(self.seeds[i, j])))
        return out

    def subset(self, n_offsets: int, n_seeds: int) -> list[Draw]:
        """The draws of the first ``n_offsets`` offsets (the zero offset first) and their
        first ``n_seeds`` seeds: a smaller, nested design (Pareto and discretisation)."""
        return [d for d in self.draws()
                if d.offset_index < n_offsets and d.index % self.n_seeds < n_seeds]

    def as_dict(self) -> dict[str, object]:
        """JSON-safe."""
        return {"seed": self.seed, "offsets": self.offsets.tolist(),
                "seeds": self.seeds.tolist(),
                "box": {"x": list(OFFSET_BOX[0]), "y": list(OFFSET_BOX[1]),
                        "theta": list(OFFSET_BOX[2])}}


def _check_int(value: object, flag: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise DesignError(f"{flag} {value}: expected an integer >= {low}")
    return int(value)


def make_design(n_offsets: int = 16, n_seeds: int = 5, seed: int = 0) -> Design:
    """Zero offset plus ``n_offsets`` Latin-hypercube offsets, each with ``n_seeds`` seeds.

    Args:
        n_offsets: Latin-hypercube offsets (>= 2); the design has n_offsets + 1 offsets.
        n_seeds: noise seeds per offset (>= 2).
        seed: the study seed (>= 0): every draw comes from ``default_rng(seed)``.

    Raises:
        DesignError: fewer than 2 offsets or seeds, or a negative seed.
    """
    n_offsets = _check_int(n_offsets, "--offsets", 2)
    n_seeds = _check_int(n_seeds, "--seeds", 2)
    seed = _check_int(seed, "--seed", 0)
    rng = np.random.default_rng(seed)
    u = latin_hypercube(n_offsets, 3, rng)
    lo = np.array([b[0] for b in OFFSET_BOX])
    hi = np.array([b[1] for b in OFFSET_BOX])
    offsets = np.vstack([np.zeros(3), lo + u * (hi - lo)])
    seeds = rng.integers(0, SEED_HIGH, size=(n_offsets + 1, n_seeds), dtype=np.int64)
    return Design(offsets, seeds, seed)
