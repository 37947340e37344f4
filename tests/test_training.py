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
