"""The benchmark harness: methods x tasks x seeds at the paper's budgets, with CIs.

A :class:`SweepSpec` (YAML/JSON or flags) names the methods (:data:`METHODS`), tasks and
seeds; :func:`run_sweep` trains each run as a subprocess (locally, or on Ray), skipping the
complete ones and resuming the rest; :func:`write_report` aggregates every ``results.json``
into success rates with 95 % confidence intervals and hours per 100k interactions.

Nothing here imports a learner, a simulator, Ray, scipy or matplotlib at import time.

Example:
    >>> from stagegym.harness import SweepSpec
    >>> [run.budget for run in SweepSpec(methods=["demo3"], tasks=["metaworld"], seeds=[1]).plan()]
    [500000, 500000, 500000, 500000, 500000]
"""

from stagegym.errors import HarnessError, SpecError
from stagegym.harness.methods import METHODS, Method, get_method, register_method, run_name
from stagegym.harness.report import Summary, SummaryRow, summarize, write_report
from stagegym.harness.runner import RunOutcome, run_sweep
from stagegym.harness.spec import PAPER_BUDGETS, SweepSpec, paper_budget
from stagegym.harness.stats import bootstrap_ci, success_ci, wilson_ci

__all__ = [
    "METHODS",
    "PAPER_BUDGETS",
    "HarnessError",
    "Method",
    "RunOutcome",
    "SpecError",
    "Summary",
    "SummaryRow",
    "SweepSpec",
    "bootstrap_ci",
    "get_method",
    "paper_budget",
    "register_method",
    "run_name",
    "run_sweep",
    "success_ci",
    "summarize",
    "wilson_ci",
    "write_report",
]
