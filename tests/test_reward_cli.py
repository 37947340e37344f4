"""``stagegym reward plot`` writes a PNG of the learned reward along rollouts;
``stagegym reward quality`` scores a learned reward on held-out rollouts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stagegym.cli import main


@pytest.mark.parametrize("task", ["ToyPickPlace", "ToyStack"])
def test_reward_plot_writes_a_png(task: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "toy.png"
    argv = ["reward", "plot", task, "--out", str(out), "--quiet"]
    argv += ["--train-episodes", "4", "--updates", "20", "--successes", "1", "--failures", "1"]
    assert main(argv) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    assert "success: 1 rollouts" in printed and f"wrote {out}" in printed
    assert "held-out rollouts: Spearman" in printed


def test_reward_plot_names_an_unknown_task(capsys: pytest.CaptureFixture[str]) -> None:
    # the CLI prints one error line with the suggestion and exits 2, like every subcommand
    assert main(["reward", "plot", "ToyPickPlaec", "--quiet"]) == 2
    assert "Did you mean 'StageGym/ToyPickPlace-v0'" in capsys.readouterr().err


def test_reward_quality_prints_the_learner_beside_floor_and_ceiling(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "quality.json"
    argv = ["reward", "quality", "ToyStack", "--episodes", "2", "--train-episodes", "4",
            "--updates", "50", "--set", "target=max_stage", "--json", str(out),
            "--quiet"]  # fmt: skip
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("StageGym/ToyStack-v0: 8 held-out episodes")
    rows = [line.split()[:2] for line in lines[2:-1]]
    expected = [
        [name, str(k)] for name in ("fitted", "untrained", "progress", "dense") for k in range(3)
    ]
    assert rows == expected  # one row per scorer and stage below success
    table = json.loads(out.read_text())
    # the task's own progress measure: gripper to A, a monotone function of the dense reward
    assert table["rows"]["progress"]["stages"][0]["pooled_rho"] == pytest.approx(1.0)
    dense = table["rows"]["dense"]["stages"][0]
    assert dense["pooled_rho"] == pytest.approx(1.0)
    assert table["num_stages"] == 3


def test_reward_quality_refuses_two_sources(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit, match="at most one of"):
        main(["reward", "quality", "ToyPickPlace", "--untrained", "--learner", "x.pt"])


def test_reward_quality_scores_a_planner_only_for_a_run() -> None:
    with pytest.raises(SystemExit, match="--planner-episodes needs --run"):
        main(["reward", "quality", "ToyPickPlace", "--untrained", "--planner-episodes", "2"])
