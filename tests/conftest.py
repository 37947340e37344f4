"""Test configuration: simulator markers skip where the simulator is missing, except in CI
(``STAGEGYM_REQUIRE_ALL=1``, set by ``.ci/run``), where a missing simulator is a failure;
fixtures more than one folder of tests uses."""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable
from pathlib import Path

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


@pytest.fixture
def empty_demo_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Callable[..., Path]:
    """Make ``tmp_path/empty.hdf5``, a valid demo file of the toy task (state observations)
    with no episodes, compact or not; the render cache is ``tmp_path/cache``."""
    import gymnasium as gym

    import stagegym  # noqa: F401 - registers the ids
    from stagegym.demos import DemoWriter

    monkeypatch.setenv("STAGEGYM_CACHE", str(tmp_path / "cache"))
    task = "StageGym/ToyPickPlace-v0"

    def make(*, compact: bool) -> Path:
        path = tmp_path / "empty.hdf5"
        env = gym.make(task, obs_mode="state", cameras=())
        kwargs = {"obs_mode": "state", "cameras": []}
        DemoWriter.for_env(path, env, env_id=task, env_kwargs=kwargs, source="test", mode="w",
                           store_observations=not compact).commit()  # fmt: skip
        env.close()
        return path

    return make
