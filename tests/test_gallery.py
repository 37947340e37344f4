"""``stagegym gallery`` on the built-in tasks: one small PNG per task, a frame per stage
change, and a line for each task it skips."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from stagegym.cli import main
from stagegym.gallery import render_gallery, stage_frames
from stagegym.specs import TaskSpec, get_spec


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("STAGEGYM_CACHE", str(tmp_path / "cache"))


def test_frames_at_each_stage_change_of_a_shipped_demo():
    from stagegym.demos import load

    frames = stage_frames("ToyStack", size=32)
    assert [caption for _, caption, _ in frames] == [
        "start", "block_a_grasped", "block_a_above_b", "success"]  # fmt: skip
    steps = [t for t, _, _ in frames]
    assert steps == sorted(steps) and steps[0] == 0
    rewards = load("ToyStack", render=False)[0].rewards  # the stage reward after each step
    for stage, t in enumerate(steps[1:], start=1):
        assert rewards[t - 1] >= stage and (t == 1 or rewards[t - 2] < stage)
    assert all(image.shape == (32, 32, 3) and image.dtype == np.uint8 for *_, image in frames)
    assert not np.array_equal(frames[0][2], frames[-1][2])


def test_cli_draws_the_builtin_tasks(tmp_path, capsys):
    out = tmp_path / "gallery"
    assert main(["gallery", "--out", str(out), "--tasks", "ToyPickPlace", "ToyStack"]) == 0
    printed = capsys.readouterr().out
    assert "2 of 2 tasks drawn" in printed
    for name, stages in (("ToyPickPlace", 2), ("ToyStack", 3)):
        path = out / f"{name}.png"
        assert f"wrote {path}" in printed
        assert path.stat().st_size < 60_000
        image = Image.open(io.BytesIO(path.read_bytes()))
        assert image.format == "PNG" and image.mode == "RGB"
        width, height = image.size
        assert width == 4 + (stages + 1) * (96 + 4)  # start + one frame per stage
        assert 96 < height < 160


def test_a_task_without_its_simulator_is_skipped_with_the_reason(tmp_path, monkeypatch):
    monkeypatch.setattr(TaskSpec, "is_installed", lambda self: self.backend == "builtin")
    log = io.StringIO()
    entries = render_gallery(tmp_path, tasks=["MetaWorldAssembly", "ToyPickPlace"], size=32,
                             log=log)  # fmt: skip
    skipped, drawn = entries
    assert skipped.path is None and drawn.path == tmp_path / "ToyPickPlace.png"
    assert skipped.task == get_spec("MetaWorldAssembly").id
    lines = log.getvalue().splitlines()
    assert lines[0] == (
        "skip StageGym/MetaWorldAssembly-v0: Meta-World is not installed "
        "(pip install 'stagegym[metaworld]')"
    )
    assert lines[1].startswith(f"wrote {tmp_path / 'ToyPickPlace.png'}")
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix == ".png") == ["ToyPickPlace.png"]
