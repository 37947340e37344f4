"""What both trainers share (:mod:`stagegym.training`): their demos, checked the same way."""

from __future__ import annotations

import pytest

from demo3_agent.config import Demo3Config
from stagegym.baselines.config import BaselineConfig
from stagegym.training import load_demos


@pytest.mark.parametrize("compact", [True, False])
@pytest.mark.parametrize("config", [Demo3Config, BaselineConfig])
def test_a_demo_file_with_no_episodes_is_named_not_its_rendered_copy(
    empty_demo_file, config, compact
) -> None:
    """The error named the render cache's copy of the file, a path the user never gave."""
    path = empty_demo_file(compact=compact)
    cfg = config(task="ToyPickPlace", obs="state", demos=str(path))
    with pytest.raises(ValueError) as info:
        load_demos(cfg)
    assert str(info.value).startswith(f"{path}: holds no episodes, no demonstrations to train on")
    assert "cache" not in str(info.value)


@pytest.mark.parametrize("trainer", ["demo3", "sac"])
def test_a_demo_file_the_trainer_cannot_use_is_one_line(
    empty_demo_file, tmp_path, capsys, trainer
) -> None:
    """A traceback ended both trainers' runs on an empty or a missing --demos file."""
    from demo3_agent.train import main as demo3_main
    from stagegym.baselines.train import main as sb3_main

    main, method = (
        (demo3_main, [])
        if trainer == "demo3"
        else (sb3_main, ["--algo", "sac", "--demos-in-buffer", "true"])
    )
    common = [*method, "--task", "ToyPickPlace", "--obs", "state", "--steps", "100",
              "--run-dir", str(tmp_path / "runs"), "--no-progress"]  # fmt: skip
    if trainer == "demo3":
        common += ["--preset", "smoke"]
    for demos, message in (
        (empty_demo_file(compact=False), "holds no episodes"),
        (tmp_path / "missing.hdf5", "missing.hdf5"),
    ):
        assert main([*common, "--demos", str(demos)]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and ": error: " in err[0] and message in err[0], err
