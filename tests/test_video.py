"""Episode videos (``stagegym.video``) and ``stagegym rollout``."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
import pytest

from stagegym.cli import main
from stagegym.video import compose_frame, write_mp4


def _read(path) -> np.ndarray:
    reader = imageio.get_reader(path)
    frames = [frame for frame in reader]  # list() asks len(), which is inf for ffmpeg
    reader.close()
    return np.stack(frames)


def test_compose_frame() -> None:
    obs = {
        "rgb_b": np.full((32, 20, 3), 200, np.uint8),
        "rgb_a": np.full((40, 10, 3), 100, np.uint8),
        "proprio": np.zeros(4, np.float32),
    }
    frame = compose_frame(obs, 1, 3)
    assert frame.shape == (46, 30, 3) and frame.dtype == np.uint8
    assert (frame[0, :10] == 100).all() and (frame[0, 10:] == 200).all()  # sorted by key
    assert (frame[35, 10:] == 0).all()  # the shorter camera padded below
    assert (frame[-1, :10] == (60, 200, 90)).all() and (frame[-1, 10:] == 40).all()
    with pytest.raises(ValueError, match="no camera images"):
        compose_frame({"proprio": obs["proprio"]}, 0, 3)


def test_write_mp4_is_atomic(tmp_path) -> None:
    frames = [np.full((70, 64, 3), 10 * i, np.uint8) for i in range(12)]
    out = write_mp4(tmp_path / "sub" / "clip.mp4", (f for f in frames), fps=10)
    assert out == tmp_path / "sub" / "clip.mp4"
    assert _read(out).shape == (12, 70, 64, 3)
    bad = [*frames[:3], np.zeros((8, 8, 3), np.uint8)]
    with pytest.raises(ValueError, match="frame of size"):
        write_mp4(tmp_path / "sub" / "clip.mp4", bad)
    assert _read(out).shape[0] == 12  # the old video stayed
    with pytest.raises(ValueError, match="no frames"):
        write_mp4(tmp_path / "empty.mp4", [])
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["clip.mp4", "sub"]


def test_rollout_cli_writes_a_video(tmp_path, capsys) -> None:
    from stagegym.video import compose_frame as reexported

    assert reexported is compose_frame
    out = tmp_path / "toy.mp4"
    assert main(["rollout", "ToyPickPlace", "--episodes", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("episode 0 seed 0: success=True max_stage=2 first step")
    assert printed[1].startswith("episode 1 seed 1: success=True")
    assert printed[-1] == f"video: {out}"
    assert _read(out).shape == (2 * 101, 70, 128, 3)  # every observation of both episodes


@pytest.mark.parametrize("fps", [0, -5, float("nan"), True])
def test_write_mp4_refuses_a_frame_rate_that_is_not_above_zero(tmp_path, fps) -> None:
    frame = np.zeros((8, 8, 3), np.uint8)
    with pytest.raises(ValueError, match=r"fps must be a number above 0 \(frames per second\)"):
        write_mp4(tmp_path / "clip.mp4", [frame] * 2, fps=fps)
    assert list(tmp_path.iterdir()) == []
