"""Robustness studies: plan, fly, store, tabulate.

* :mod:`auvsim.study.plan` - the study file, validated whole at load, expanded into runs.
* :mod:`auvsim.study.version` - what code, packages, model and tuning produced a result.
* :mod:`auvsim.study.store` - typed run records in JSON-lines shards, per results generation.
* :mod:`auvsim.study.execute` - one run in a worker; serial, process-pool and Dask executors.
* :mod:`auvsim.study.sweep` - a study into a folder: resume, versions, interruption, outputs.
* :mod:`auvsim.study.stats` - bootstrap intervals, paired comparisons, Sobol indices.
* :mod:`auvsim.study.tables`, :mod:`auvsim.study.figures` - the outputs, from records alone.
"""

from auvsim.study.plan import (CONTROLLER_KINDS, PLANT_KINDS, SCALAR_METRICS, PlanTooLarge, PlannedRun, Study,
                               StudyError, expand_study, load_study, monte_carlo_draws, monte_carlo_samples,
                               plan_size, run_id, study_from_mapping)
from auvsim.study.store import ResultStore, RunRecord, RunStatus
from auvsim.study.sweep import SweepError, SweepReport, load_records, run_sweep, write_outputs
from auvsim.study.version import ResultsVersion, VersionMismatch

__all__ = ["CONTROLLER_KINDS", "PLANT_KINDS", "SCALAR_METRICS", "PlanTooLarge", "PlannedRun", "ResultStore",
           "ResultsVersion", "RunRecord", "RunStatus", "Study", "StudyError", "SweepError", "SweepReport",
           "VersionMismatch", "expand_study", "load_records", "load_study", "monte_carlo_draws", "monte_carlo_samples",
           "plan_size", "run_id", "run_sweep", "study_from_mapping", "write_outputs"]
