"""``stagegym reward plot`` writes a PNG of the learned reward along rollouts."""

from __future__ import annotations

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


def test_reward_plot_names_an_unknown_task(capsys: pytest.CaptureFixture[str]) -> None:
    # the CLI prints one error line with the suggestion and exits 2, like every subcommand
    assert main(["reward", "plot", "ToyPickPlaec", "--quiet"]) == 2
    assert "Did you mean 'StageGym/ToyPickPlace-v0'" in capsys.readouterr().err
