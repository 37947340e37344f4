"""Test configuration: simulator markers skip where the simulator is missing, except in CI
(``STAGEGYM_REQUIRE_ALL=1``, set by ``.ci/run``), where a missing simulator is a failure."""

from __future__ import annotations

import importlib.util
import os

# Two test workers share two cores: more than one BLAS/OpenMP thread per worker makes small
# torch ops wait on descheduled threads (measured 200x slower), so each worker gets one.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import pytest

_SIMULATORS = {"maniskill": "mani_skill", "metaworld": "metaworld", "robosuite": "robosuite",
               "robotics": "gymnasium_robotics"}  # fmt: skip


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    require_all = os.environ.get("STAGEGYM_REQUIRE_ALL") == "1"
    for item in items:
        for marker, module in _SIMULATORS.items():
            if marker in item.keywords and importlib.util.find_spec(module) is None:
                if require_all:
                    raise pytest.UsageError(
                        f"{item.nodeid} needs {module} but it is not installed "
                        "(STAGEGYM_REQUIRE_ALL=1)"
                    )
                item.add_marker(pytest.mark.skip(reason=f"{module} not installed"))
