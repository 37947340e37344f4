"""LeRobot export (built-in task): both layouts read back with pyarrow and imageio-ffmpeg,
compared with the demo file frame by frame."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from stagegym.cli import main
from stagegym.demos import load
from stagegym.demos.lerobot import export_lerobot, iter_video_frames, task_description

from .helpers import TOY

pq = pytest.importorskip("pyarrow.parquet")

CAMERAS = ("hand", "top")


def _frames(path) -> np.ndarray:
    return np.stack(list(iter_video_frames(path)))


def _check_episode(columns: dict, episode, number: int, first_index: int, fps: int) -> None:
    """The parquet rows of one episode against the demo file's episode."""
    steps = episode.num_samples
    np.testing.assert_array_equal(np.stack(columns["action"]), episode.actions)
    np.testing.assert_array_equal(
        np.stack(columns["observation.state"]), episode.observations["proprio"][:-1]
    )
    np.testing.assert_array_equal(np.asarray(columns["next.reward"], np.float32), episode.rewards)
    np.testing.assert_array_equal(columns["next.stage"], episode.rewards)  # reward_mode stages
    done = np.asarray(columns["next.done"])
    assert done[-1] and not done[:-1].any()
    flags = np.asarray(columns["next.stage_flags"])
    assert flags.shape == (steps, 2)
    np.testing.assert_array_equal(flags[:, -1], columns["next.success"])
    assert bool(np.any(columns["next.success"])) == bool(episode.success)
    np.testing.assert_array_equal(columns["frame_index"], np.arange(steps))
    np.testing.assert_array_equal(columns["episode_index"], np.full(steps, number))
    np.testing.assert_array_equal(columns["index"], first_index + np.arange(steps))
    np.testing.assert_array_equal(columns["task_index"], np.zeros(steps))
    np.testing.assert_allclose(columns["timestamp"], np.arange(steps) / fps, rtol=0, atol=1e-6)


def _check_video(frames: np.ndarray, images: np.ndarray) -> None:
    """An episode's decoded frames against its images (H.264 is lossy: close, not equal)."""
    assert frames.shape == images.shape
    error = np.abs(frames.astype(np.int16) - images.astype(np.int16)).mean()
    assert error < 6, error


@pytest.fixture(scope="module")
def v3(tmp_path_factory):
    """The shipped ToyPickPlace demos (10 episodes) exported in LeRobot's current layout."""
    folder = tmp_path_factory.mktemp("lerobot")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("STAGEGYM_CACHE", str(folder / "cache"))
        export_lerobot(TOY, folder / "v3")
        ours = load(TOY)
    return folder / "v3", ours


def test_v3_layout_info_and_tasks(v3):
    root, ours = v3
    files = sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())
    assert files == [
        "data/chunk-000/file-000.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
        *[f"videos/observation.images.{c}/chunk-000/file-000.mp4" for c in CAMERAS],
    ]
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10
    assert info["total_episodes"] == len(ours) and info["total_frames"] == ours.total_steps
    assert info["total_tasks"] == 1 and info["splits"] == {"train": f"0:{len(ours)}"}
    assert info["data_path"].format(chunk_index=0, file_index=0) == files[0]
    video = info["video_path"].format(video_key="observation.images.top", chunk_index=0,
                                      file_index=0)  # fmt: skip
    assert video == files[-1]
    features = info["features"]
    assert features["observation.images.top"]["dtype"] == "video"
    assert features["observation.images.top"]["shape"] == [64, 64, 3]
    assert features["observation.state"] == {"dtype": "float32", "shape": [5], "names": None}
    assert features["action"]["shape"] == [3]
    assert features["next.stage_flags"]["names"] == ["block_grasped", "success"]
    for key in ("episode_index", "frame_index", "index", "task_index", "timestamp", "next.reward",
                "next.done"):  # fmt: skip
        assert features[key]["shape"] == [1]
    tasks = pq.read_table(root / "meta/tasks.parquet")
    assert tasks.column("task").to_pylist() == [task_description(TOY)]
    assert tasks.column("task_index").to_pylist() == [0]
    # LeRobot reads it with pandas, which takes the task text as the index from this
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]


def test_v3_round_trip(v3):
    root, ours = v3
    data = pq.read_table(root / "data/chunk-000/file-000.parquet").to_pydict()
    episodes = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["episode_index"] for e in episodes] == list(range(len(ours)))
    videos = {c: _frames(root / f"videos/observation.images.{c}/chunk-000/file-000.mp4")
              for c in CAMERAS}  # fmt: skip
    for camera in CAMERAS:
        assert len(videos[camera]) == ours.total_steps  # one frame per row
    for number, (row, episode) in enumerate(zip(episodes, ours, strict=True)):
        start, stop = row["dataset_from_index"], row["dataset_to_index"]
        assert stop - start == row["length"] == episode.num_samples
        assert row["tasks"] == [task_description(TOY)]
        assert (row["seed"], row["success"], row["max_stage"]) == (
            episode.seed, episode.success, episode.max_stage)  # fmt: skip
        columns = {k: v[start:stop] for k, v in data.items()}
        _check_episode(columns, episode, number, start, fps=10)
        for camera in CAMERAS:
            key = f"videos/observation.images.{camera}"
            first = round(row[f"{key}/from_timestamp"] * 10)
            assert round(row[f"{key}/to_timestamp"] * 10) - first == episode.num_samples
            shown = videos[camera][first : first + episode.num_samples]
            _check_video(shown, episode.observations[f"rgb_{camera}"][:-1])
        assert row["stats/action/count"] == [episode.num_samples]
        mean = episode.actions.astype(np.float64).mean(axis=0)
        np.testing.assert_allclose(row["stats/action/mean"], mean)


def test_v3_stats(v3):
    root, ours = v3
    stats = json.loads((root / "meta/stats.json").read_text())
    actions = np.concatenate([e.actions for e in ours]).astype(np.float64)
    np.testing.assert_allclose(stats["action"]["mean"], actions.mean(axis=0))
    np.testing.assert_allclose(stats["action"]["std"], actions.std(axis=0))
    np.testing.assert_allclose(stats["action"]["min"], actions.min(axis=0))
    assert stats["action"]["count"] == [ours.total_steps]
    np.testing.assert_allclose(stats["action"]["q50"], np.quantile(actions, 0.5, axis=0))
    top = np.concatenate([e.observations["rgb_top"][:-1] for e in ours]) / 255.0
    image = {k: np.asarray(v) for k, v in stats["observation.images.top"].items()}
    assert image["mean"].shape == image["q99"].shape == (3, 1, 1)
    np.testing.assert_allclose(image["mean"].ravel(), top.mean(axis=(0, 1, 2)))
    np.testing.assert_allclose(image["std"].ravel(), top.std(axis=(0, 1, 2)))
    np.testing.assert_allclose(image["max"].ravel(), top.max(axis=(0, 1, 2)))
    assert stats["observation.images.top"]["count"] == [ours.total_steps]
    assert stats["next.reward"]["max"] == [2.0]


def test_v21_round_trip(toy_compact, tmp_path):
    """Two episodes in LeRobot 0.3's layout: a parquet and an mp4 per camera per episode."""
    root = tmp_path / "v21"
    export_lerobot(toy_compact, root, codebase_version="v2.1", fps=20)
    ours = load(toy_compact)
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v2.1" and info["fps"] == 20
    assert (info["total_episodes"], info["total_videos"], info["total_chunks"]) == (2, 4, 1)
    files = sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())
    expected = [f"data/chunk-000/episode_00000{i}.parquet" for i in (0, 1)]
    expected += [f"meta/{n}" for n in ("episodes.jsonl", "episodes_stats.jsonl", "info.json",
                                       "stats.json", "tasks.jsonl")]  # fmt: skip
    expected += [f"videos/chunk-000/observation.images.{c}/episode_00000{i}.mp4"
                 for c in CAMERAS for i in (0, 1)]  # fmt: skip
    assert files == expected
    assert info["data_path"].format(episode_chunk=0, episode_index=1) == expected[1]
    video = info["video_path"].format(episode_chunk=0, video_key="observation.images.top",
                                      episode_index=1)  # fmt: skip
    assert video == expected[-1]
    lines = (root / "meta/episodes.jsonl").read_text().splitlines()
    episodes = [json.loads(line) for line in lines]
    assert [(e["episode_index"], e["length"]) for e in episodes] == [
        (i, e.num_samples) for i, e in enumerate(ours)]  # fmt: skip
    tasks = [json.loads(line) for line in (root / "meta/tasks.jsonl").read_text().splitlines()]
    assert tasks == [{"task_index": 0, "task": task_description(TOY)}]
    per_episode = (root / "meta/episodes_stats.jsonl").read_text().splitlines()
    assert [json.loads(line)["episode_index"] for line in per_episode] == [0, 1]
    start = 0
    for number, episode in enumerate(ours):
        table = pq.read_table(root / expected[number])
        assert table.num_rows == episode.num_samples
        _check_episode(table.to_pydict(), episode, number, start, fps=20)
        start += episode.num_samples
        for camera in CAMERAS:
            frames = _frames(root / expected[-4 + 2 * CAMERAS.index(camera) + number])
            _check_video(frames, episode.observations[f"rgb_{camera}"][:-1])


def test_cli_state_export_writes_no_videos(toy_compact, tmp_path, capsys):
    out = tmp_path / "state"
    args = ["demos", "export-lerobot", str(toy_compact), "--out", str(out)]
    assert main([*args, "--obs-mode", "state", "--fps", "5", "--task", "lift it", "--quiet"]) == 0
    assert f"wrote LeRobot dataset (v3.0) {out}" in capsys.readouterr().out
    assert not (out / "videos").exists()
    info = json.loads((out / "meta/info.json").read_text())
    assert info["video_path"] is None and info["fps"] == 5
    assert {"observation.state", "observation.environment_state"} <= set(info["features"])
    assert not any(k.startswith("observation.images") for k in info["features"])
    data = pq.read_table(out / "data/chunk-000/file-000.parquet").to_pydict()
    ours = load(toy_compact, obs_mode="state")
    steps = ours[0].num_samples
    np.testing.assert_array_equal(
        np.stack(data["observation.environment_state"][:steps]), ours[0].observations["state"][:-1]
    )
    np.testing.assert_allclose(data["timestamp"][:steps], np.arange(steps) / 5, atol=1e-6)
    assert pq.read_table(out / "meta/tasks.parquet").column("task").to_pylist() == ["lift it"]


def test_cli_refuses_a_folder_with_files_and_bad_flags(toy_compact, tmp_path, capsys):
    out = tmp_path / "full"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    args = ["demos", "export-lerobot", str(toy_compact), "--out", str(out), "--quiet"]
    assert main(args) == 2
    assert f"{out}: exists and is not an empty folder" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full"]  # no temporary folder left
    for flag, value in (("--fps", "0"), ("--codebase-version", "v2.0")):
        with pytest.raises(SystemExit) as exit_info:
            main([*args, flag, value])
        assert exit_info.value.code == 2
    with pytest.raises(ValueError, match="need even sizes"):
        export_lerobot(toy_compact, tmp_path / "odd", image_size=15)
    assert not (tmp_path / "odd").exists()


def test_without_pyarrow_the_error_names_the_extra(toy_compact, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # `import pyarrow` raises ImportError
    with pytest.raises(ImportError, match=r"pip install 'stagegym\[lerobot\]'"):
        export_lerobot(toy_compact, tmp_path / "x")
