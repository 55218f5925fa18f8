"""
The experiment pipeline: runs of algorithm configurations on environments over seeds, their statistics, figures
and tables. ``sb3-pip reproduce`` (:mod:`sb3_pip.reproduce`), ``benchmarks/sample_efficiency.py`` and
``benchmarks/task_suite.py`` are configurations of it.

- :mod:`~sb3_pip.experiments.specs`: a run (:class:`RunSpec`: an :class:`AlgoConfig`, an environment, a seed, a
  budget in episodes or in environment steps, the evaluation period, its result file and its trainer);
- :mod:`~sb3_pip.experiments.runner`: finished runs reused only with their settings (:func:`plan`), the others
  trained (:func:`execute`, :func:`run`; both for a benchmark: :func:`reuse_or_run`), one JSON record per run
  (:mod:`~sb3_pip.experiments.records`);
- :mod:`~sb3_pip.experiments.launcher`: where runs execute (:class:`LocalLauncher`: ``jobs`` local processes);
- the trainers: :mod:`~sb3_pip.experiments.training` (in-process, the model built from rl-zoo-style YAML by
  :mod:`~sb3_pip.experiments.hyperparams`, evaluated by :mod:`~sb3_pip.experiments.evaluation`) and
  :mod:`~sb3_pip.experiments.zoo_runs` (an ``sb3-pip train`` subprocess);
- :mod:`~sb3_pip.experiments.checkpoints`: an in-process run's checkpoints, from which a stopped run goes on;
- :mod:`~sb3_pip.experiments.envs`: each environment's evaluation mode;
- :mod:`~sb3_pip.experiments.stats`, :mod:`~sb3_pip.experiments.plots`, :mod:`~sb3_pip.experiments.tables`:
  interquartile means with bootstrap intervals, moving averages and episodes to a threshold; band plots; Markdown and
  JSON summaries.
"""

from sb3_pip.experiments.launcher import Launcher, LocalLauncher, Outcome
from sb3_pip.experiments.records import RunResult, load_record, load_results
from sb3_pip.experiments.runner import Plan, execute, plan, report, reuse_or_run, run
from sb3_pip.experiments.specs import AlgoConfig, RunSpec

__all__ = [
    "AlgoConfig",
    "Launcher",
    "LocalLauncher",
    "Outcome",
    "Plan",
    "RunResult",
    "RunSpec",
    "execute",
    "load_record",
    "load_results",
    "plan",
    "report",
    "reuse_or_run",
    "run",
]
