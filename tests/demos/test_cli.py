"""``stagegym demos ...`` commands end to end on the toy task."""

from __future__ import annotations

import json

import gymnasium as gym
import h5py
import imageio.v2 as imageio
import pytest

from stagegym.cli import main
from stagegym.demos import load

from .helpers import TOY


def test_inspect(toy_file, capsys):
    assert main(["demos", "inspect", str(toy_file), "--episodes", "--width", "150"]) == 0
    out = capsys.readouterr().out
    assert TOY in out and "3/3" in out and "0: 0  1: 0  2: 3" in out
    assert "(64, 64, 3) uint8" in out


def test_render(toy_compact, tmp_path, capsys, monkeypatch):
    out = tmp_path / "r.hdf5"
    code = main(
        [
            "demos",
            "render",
            str(toy_compact),
            "--image-size",
            "40",
            "--cameras",
            "top",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    assert load(out)[0].observations["rgb_top"].shape == (101, 40, 40, 3)
    with h5py.File(out, "r") as fh:
        recorded = json.loads(fh.attrs["env_kwargs"])
    assert recorded == {"obs_mode": "rgb", "cameras": ["top"], "image_size": 40}
    gym.make(TOY, **recorded).close()
    # by default in the current folder, never beside the source (a shipped file's folder is
    # site-packages)
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    args = ["demos", "render", str(toy_compact), "--image-size", "40", "--quiet"]
    assert main(args) == 0 and main([*args, "--obs-mode", "rgb+state"]) == 0
    assert sorted(p.name for p in here.iterdir()) == [
        "compact-40px-rgb-state.hdf5",
        "compact-40px.hdf5",
    ]
    assert not (toy_compact.parent / "compact-40px.hdf5").exists()


def test_video(toy_compact, tmp_path):
    out = tmp_path / "v.mp4"
    assert main(["demos", "video", str(toy_compact), str(out), "--episodes", "1"]) == 0
    reader = imageio.get_reader(out)
    frames = [frame for frame in reader]  # list() asks len(), which is inf for ffmpeg
    reader.close()
    assert len(frames) == 101 + 5  # every observation, then half a second held
    assert frames[0].shape[0] >= 256 and frames[0].std() > 10  # upscaled, not blank


@pytest.mark.parametrize("fps", ["-5", "0", "2.5"])
def test_video_refuses_a_frame_rate_below_one_when_parsing(fps, tmp_path, monkeypatch, capsys):
    """-5 was an ffmpeg traceback after the rendering, 0 a video at 16 fps."""
    monkeypatch.setattr("stagegym.demos.video.write_video", _never)
    out = tmp_path / "v.mp4"
    with pytest.raises(SystemExit) as exit_info:
        main(["demos", "video", TOY, str(out), "--fps", fps])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == (
        "stagegym demos video: error: argument --fps: frames per second must be a whole "
        f"number of 1 or more, got '{fps}'"
    )
    assert list(tmp_path.iterdir()) == []


def test_generate_and_report(tmp_path, capsys):
    out = tmp_path / "g.hdf5"
    assert main(["demos", "generate", "ToyPickPlace", "-n", "2", "--out", str(out), "--quiet"]) == 0
    assert load(out).seeds == [0, 1]
    assert main(["demos", "generate", "ToyPickPlace", "-n", "3", "--report", "--quiet"]) == 0
    assert "100 %" in capsys.readouterr().out


def test_generate_writes_to_the_current_folder_by_default(tmp_path, monkeypatch, capsys):
    from stagegym.demos.manifest import datasets_dir

    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in datasets_dir().rglob("*"))
    assert main(["demos", "generate", "ToyPickPlace", "-n", "1", "--quiet"]) == 0
    written = tmp_path / "ToyPickPlace.hdf5"
    assert f"wrote {written.resolve()}" in capsys.readouterr().out  # where, in full
    assert load(written).seeds == [0]
    assert sorted(p.name for p in datasets_dir().rglob("*")) == before  # nothing in the package


def test_generate_compact_and_report_a_three_stage_task(tmp_path, capsys):
    out = tmp_path / "stack.hdf5"
    argv = ["demos", "generate", "ToyStack", "-n", "2", "--compact", "--out", str(out)]
    assert main([*argv, "--quiet"]) == 0
    with load(out, render=False) as ds:
        assert ds.compact and ds.num_stages == 3 and ds.seeds == [0, 1]
        assert ds[0].observations == {} and ds[0].rewards.max() == 3
    assert main(["demos", "inspect", str(out)]) == 0
    assert "0: 0  1: 0  2: 0  3: 2" in capsys.readouterr().out
    assert main(["demos", "generate", "ToyStack", "-n", "20", "--report", "--quiet"]) == 0
    report = capsys.readouterr().out
    assert "toy-stack-scripted" in report and "100 %" in report


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["demos", "inspect", "missing.hdf5"], "missing.hdf5: no such demo file"),
        (["demos", "inspect", "NoSuchTask"], "not a task id"),
        (["demos", "generate", "NoSuchTask", "-n", "1"], "Unknown StageGym task"),
    ],
)
def test_errors_are_one_line(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def _never(*args, **kwargs):
    raise AssertionError("the work started before the output path was checked")


def test_an_output_folder_is_refused_before_any_work(toy_compact, tmp_path, monkeypatch, capsys):
    folder = tmp_path / "adir"
    folder.mkdir()
    monkeypatch.setattr("stagegym.demos.generate.run_episode", _never)
    monkeypatch.setattr("stagegym.demos.replay.replay_in_file", _never)
    commands = [
        ["generate", "ToyPickPlace", "-n", "1", "--out", str(folder), "--quiet"],
        ["render", str(toy_compact), "--image-size", "32", "--out", str(folder), "--quiet"],
        ["video", str(toy_compact), str(folder)],
        ["export-robomimic", str(toy_compact), str(folder), "--quiet"],
    ]
    for command in commands:
        assert main(["demos", *command]) == 2, command
        err = capsys.readouterr().err
        assert f"error: {folder}: is a folder; name a file to write" in err, (command, err)
    assert not list(folder.iterdir())  # nor any temporary file beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir"]
    below_a_file = tmp_path / "notes.txt"
    below_a_file.write_text("")
    out = below_a_file / "toy.hdf5"
    assert main(["demos", "generate", "ToyPickPlace", "-n", "1", "--out", str(out), "--quiet"]) == 2
    assert f"{below_a_file} is a file" in capsys.readouterr().err
