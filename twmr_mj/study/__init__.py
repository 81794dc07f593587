"""The comparison study (issue 10): BSMC vs BFSMC on the same draws, verdicts from intervals.

Modules: :mod:`~twmr_mj.study.experiments` (the registry), :mod:`~twmr_mj.study.design`
(offsets x noise seeds), :mod:`~twmr_mj.study.stats` (paired cluster bootstrap, t-interval,
verdicts), :mod:`~twmr_mj.study.core` (protocols, tasks, failures, analysis),
:mod:`~twmr_mj.study.runner` (process pool / Dask / batched engine),
:mod:`~twmr_mj.study.report` (Markdown and figures).
"""

from twmr_mj.study.core import (
    SS_MAX_BOUND,
    StudyConfig,
    StudyError,
    StudyResult,
    analyse,
    failure,
    plan_study,
    run_study,
)
from twmr_mj.study.design import Design, Draw, make_design
from twmr_mj.study.stats import Comparison, compare_paired

__all__ = ["SS_MAX_BOUND", "Comparison", "Design", "Draw", "StudyConfig", "StudyError",
           "StudyResult", "analyse", "compare_paired", "failure", "make_design", "plan_study",
           "run_study"]
