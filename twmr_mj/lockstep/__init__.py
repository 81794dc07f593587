"""Lockstep batch engine: N scenario runs stepping together on ``mujoco.batch.Batch``.

The scalar modules (``twmr_mj.controllers``, ``twmr_mj.estimator``, ``twmr_mj.metrics``,
``twmr_mj.loop``) stay the reference for single runs; each module here mirrors one of them over
arrays with a leading batch axis and is tested against it:

* :mod:`twmr_mj.lockstep.vec`: angle wrap and the exact (``math``) transcendental maps.
* :mod:`twmr_mj.lockstep.controllers`: backstepping, BSMC, BFSMC (fuzzy table over arrays), PI.
* :mod:`twmr_mj.lockstep.estimator`: the EKF (predict, update, gate).
* :mod:`twmr_mj.lockstep.metrics`: the performance indices, accumulated per block of steps.
* :mod:`twmr_mj.lockstep.streams`: sensor noise and fault draws, laid out on the step grid.
* :mod:`twmr_mj.lockstep.engine`: the loop (``run_batch``, ``run_tasks``).
"""

from twmr_mj.lockstep.engine import (
    BatchInputError,
    BatchRunResult,
    run_batch,
    run_tasks,
)

__all__ = ["BatchInputError", "BatchRunResult", "run_batch", "run_tasks"]
