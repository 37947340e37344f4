"""``demo3-eval`` on a checkpoint of a tiny run, the ``--preset`` sizes and their override
rule, and the console scripts of ``pyproject.toml``."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest
from tiny_agent import TINY  # tests/demo3_agent is on sys.path (pytest prepend import mode)

from demo3_agent.config import SIZE_PRESETS, Demo3Config
from demo3_agent.evaluate import evaluate_run, main
from demo3_agent.train import build_parser, train
from stagegym.dataclass_cli import parse_config

ROOT = Path(__file__).parents[2]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 100-step tdmpc2 run of the tiny agent (random seeding, no update): its checkpoint."""
    folder = tmp_path_factory.mktemp("runs")
    cfg = Demo3Config(**TINY, mode="tdmpc2", obs="state", steps=100, seed_steps=100,
                      seed_burst=False, eval_every=100, eval_episodes=1, save_video=False,
                      run_dir=str(folder), run_name="tiny")  # fmt: skip
    train(cfg, progress=False)
    return folder / "tiny"


def test_eval_prints_success_rate_and_max_stage(run_dir, capsys):
    assert main([str(run_dir), "--episodes", "2", "--seed", "5"]) == 0
    out = capsys.readouterr().out
    assert "StageGym/ToyPickPlace-v0 tdmpc2 seed 1, planner at step 100: success rate" in out
    assert "over 2 episodes (seeds 5-6), max stage" in out and "of 2" in out


def test_eval_defaults_to_the_runs_own_evaluation(run_dir):
    result = evaluate_run(run_dir, policy="prior")
    assert (result["seed"], result["episodes"], result["step"]) == (1_001_000, 1, 100)
    assert len(result["successes"]) == 1 and result["video"] is None
    again = evaluate_run(run_dir / "checkpoint.pt", policy="prior")  # the file itself
    assert again["successes"] == result["successes"] and again["return"] == result["return"]


@pytest.mark.filterwarnings("error::DeprecationWarning")  # cameras through obs_mode='rgb+state'
def test_eval_writes_a_video_of_a_state_run(run_dir, tmp_path, capsys):
    video = tmp_path / "out" / "eval.mp4"
    assert main([str(run_dir), "--episodes", "1", "--policy", "prior", "--video", str(video)]) == 0
    assert f"video: {video}" in capsys.readouterr().out
    assert video.stat().st_size > 0 and not list(video.parent.glob("*.partial"))


def test_eval_of_a_missing_or_corrupt_checkpoint_is_one_line(run_dir, tmp_path, capsys):
    assert main([str(tmp_path / "nowhere")]) == 1
    assert "demo3-eval: error:" in capsys.readouterr().err
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.json").write_text((run_dir / "config.json").read_text())
    (broken / "checkpoint.pt").write_bytes(b"not a checkpoint")
    assert main([str(broken)]) == 1
    err = capsys.readouterr().err
    assert "demo3-eval: error:" in err and "checkpoint.pt: unreadable checkpoint" in err
    assert "Traceback" not in err
    (broken / "config.json").unlink()
    assert main([str(broken / "checkpoint.pt")]) == 1
    assert "config.json" in capsys.readouterr().err


class _Payload:
    """What a malicious checkpoint pickles: unpickling it calls ``open(marker, "w")``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_a_checkpoint_with_pickled_code_is_refused_unrun(run_dir, tmp_path, capsys):
    import torch

    assert torch.load(run_dir / "checkpoint.pt", weights_only=True)["state"]["step"] == 100
    evil = tmp_path / "evil"
    evil.mkdir()
    (evil / "config.json").write_text((run_dir / "config.json").read_text())
    marker = tmp_path / "ran"
    ckpt = torch.load(run_dir / "checkpoint.pt", weights_only=True)
    ckpt["state"]["payload"] = _Payload(marker)
    torch.save(ckpt, evil / "checkpoint.pt")
    assert main([str(evil)]) == 1
    err = capsys.readouterr().err
    assert f"{evil / 'checkpoint.pt'}: refused: it holds pickled Python objects" in err, err
    assert "could run any code" in err and "Traceback" not in err
    assert not marker.exists()
    torch.load(evil / "checkpoint.pt", weights_only=False)  # what used to happen: it runs
    assert marker.exists()


@pytest.mark.parametrize(
    ("flag", "message"),
    [
        ("--eval-every=0", "eval_every must be >= 1, got 0"),
        ("--eval-episodes=0", "eval_episodes must be >= 1, got 0"),
        ("--steps=-5", "steps must be >= 1, got -5"),
        ("--checkpoint-every=0", "checkpoint_every must be >= 1, got 0"),
        ("--demo-ratio=1.5", r"demo_ratio must be in \(0, 1\), got 1.5"),
        ("--utd=-1", r"utd must be > 0 \(updates per env step\), got -1"),
        ("--batch-size=0", "batch_size must be >= 1, got 0"),
        ("--num-demos=0", "num_demos must be >= 1 or None, got 0"),
    ],
)
def test_out_of_range_flags_are_refused_when_parsed(flag, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        parse_config(build_parser(), Demo3Config, ["--task=ToyPickPlace", "--preset=smoke", flag])
    assert exit_.value.code == 2
    assert re.search(message, capsys.readouterr().err)
    with pytest.raises(ValueError, match=message):
        Demo3Config(task="ToyPickPlace", preset="smoke", **_field(flag))


def _field(flag: str) -> dict:
    name, value = flag.removeprefix("--").split("=")
    return {name.replace("-", "_"): float(value) if "." in value else int(value)}


def test_presets_fill_what_is_not_given():
    paper = Demo3Config(task="ToyPickPlace")  # the paper's sizes are the defaults
    assert (paper.preset, paper.obs, paper.model_size, paper.latent_dim, paper.num_samples,
            paper.iterations, paper.batch_size, paper.bc_steps) == (
            "paper", "rgb", "5M", 512, 512, 6, 256, 20_000)  # fmt: skip
    cpu = Demo3Config(task="ToyPickPlace", preset="cpu")
    assert {k: getattr(cpu, k) for k in SIZE_PRESETS["cpu"]} == SIZE_PRESETS["cpu"]
    assert (cpu.num_q, cpu.eval_episodes, cpu.seed_steps) == (5, 10, 1000)  # paper, schedule
    smoke = Demo3Config(task="ToyPickPlace", preset="smoke")
    assert {k: getattr(smoke, k) for k in SIZE_PRESETS["smoke"]} == SIZE_PRESETS["smoke"]
    assert Demo3Config.from_dict(cpu.to_dict()) == cpu  # a saved config loads as it ran
    with pytest.raises(ValueError, match="preset must be one of"):
        Demo3Config(task="ToyPickPlace", preset="huge")


def test_explicit_flags_win_over_the_preset():
    argv = ["--task", "ToyPickPlace", "--preset", "cpu", "--batch-size", "256",
            "--obs", "rgb", "--bc-steps", "0", "--mlp-dim", "384"]  # fmt: skip
    cfg, _ = parse_config(build_parser(), Demo3Config, argv)
    # 256 and rgb are the paper's defaults: given explicitly, they still win over cpu's
    assert (cfg.batch_size, cfg.obs, cfg.bc_steps, cfg.mlp_dim) == (256, "rgb", 0, 384)
    assert (cfg.num_samples, cfg.latent_dim) == (128, 128)  # the rest from the preset
    smoke = Demo3Config(task="ToyPickPlace", preset="smoke", seed_steps=0, model_size="5M")
    assert smoke.seed_steps == 0  # 0 given is not "unset"
    assert (smoke.latent_dim, smoke.mlp_dim) == (512, 512)  # a model size given sets widths
    with pytest.raises(SystemExit):
        parse_config(build_parser(), Demo3Config, ["--preset", "huge"])


def test_console_scripts_resolve():
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["demo3-train"] == "demo3_agent.train:main"
    assert scripts["demo3-eval"] == "demo3_agent.evaluate:main"
    for target in scripts.values():
        module, _, name = target.partition(":")
        assert callable(getattr(importlib.import_module(module), name))


def test_probe_tables_the_learned_term_by_steps_before_the_transition(tmp_path, capsys):
    from demo3_agent.probe import main as probe_main

    cfg = Demo3Config(**TINY, mode="demo3", obs="state", steps=110, seed_steps=100,
                      bc_steps=5, bc_eval_every=5, eval_every=110, eval_episodes=1,
                      save_video=False, run_dir=str(tmp_path), run_name="tiny")  # fmt: skip
    train(cfg, progress=False)
    assert probe_main([str(tmp_path / "tiny"), "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "the last 2 online episodes, 10 demos" in out
    assert "stage 0:" in out and "stage 1:" in out
    # the shipped demos all pass stage 0, some within 1-2 steps of their grasp
    row = next(line for line in out.splitlines() if "passes in 1-2" in line)
    assert re.search(r"[+-]\d\.\d\d \(\s*\d+\)$", row), row
