"""``stagegym train METHOD``: the methods listed, each run through its trainer with the
given flags, and an unknown method named with suggestions."""

from __future__ import annotations

import subprocess
import sys

import pytest

from stagegym.cli import main
from stagegym.evaluation import read_results
from stagegym.harness import train_cli
from stagegym.harness.methods import METHODS, Method

pytest.importorskip("stable_baselines3")

TOY = ["--task", "ToyPickPlace", "--seed", "1", "--no-progress"]


def _help(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(list(argv))
    assert exit_info.value.code == 0
    return capsys.readouterr().out


def test_help_names_train_and_lists_every_method(capsys):
    assert "train" in _help(capsys, "--help")
    text = _help(capsys, "train", "--help")
    assert all(f"  {name} " in text for name in METHODS)


def test_method_help_shows_its_command_and_flags(capsys):
    text = _help(capsys, "train", "sac+reward", "--help")
    assert "-m stagegym.baselines.train --algo sac --learned-reward true" in text
    assert "--learning-starts" in text  # the trainer's own flags
    text = _help(capsys, "train", "tdmpc2", "--help")
    assert "--mode tdmpc2" in text and "--preset" in text and "--bc-steps" in text


def test_unknown_method_is_one_line_with_suggestions(capsys):
    assert main(["train", "dmeo3", *TOY]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: unknown method 'dmeo3'") and "Did you mean 'demo3'" in err
    assert "Traceback" not in err


def test_demo3_with_the_smoke_preset(tmp_path, capsys):
    argv = ["train", "demo3", *TOY, "--preset", "smoke", "--steps", "200",
            "--device", "cpu", "--threads", "1", "--run-dir", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    assert "final success rate" in capsys.readouterr().out
    results = read_results(tmp_path / "ToyPickPlace-demo3-s1")
    assert results["method"] == "demo3" and results["complete"] and results["steps"] == 200
    assert results["bc_eval"] is not None  # phase 1 ran


@pytest.mark.parametrize("method", ["sac", "ppo"])
def test_sb3_methods_for_a_few_steps(method, tmp_path, capsys):
    argv = ["train", method, *TOY, "--obs", "state", "--steps", "200", "--eval-every", "100",
            "--eval-episodes", "1", "--learning-starts", "100", "--n-steps", "100",
            "--batch-size", "50", "--device", "cpu", "--threads", "1",
            "--run-dir", str(tmp_path), "--run-name", "run"]  # fmt: skip
    assert main(argv) == 0
    assert f"{method} seed 1: 200 steps" in capsys.readouterr().out
    results = read_results(tmp_path / "run")
    assert results["method"] == method and [p["step"] for p in results["curve"]] == [100, 200]


def test_a_trainer_without_main_runs_as_a_subprocess(monkeypatch):
    # a module with no main(): what a registered learner outside StageGym may be
    module = "stagegym.harness.spec"
    method = Method("mine", "custom", module, ("--variant", "a"), "my learner")
    monkeypatch.setitem(METHODS, "mine", method)
    launched: list[list[str]] = []

    def fake_run(command: list[str]) -> subprocess.CompletedProcess:
        launched.append(command)
        return subprocess.CompletedProcess(command, 3)

    monkeypatch.setattr(train_cli.subprocess, "run", fake_run)
    assert main(["train", "mine", "--task", "ToyPickPlace", "--steps", "5"]) == 3
    assert launched == [[sys.executable, "-m", module, "--variant", "a",
                         "--task", "ToyPickPlace", "--steps", "5"]]  # fmt: skip


def test_a_missing_trainer_module_is_one_line(monkeypatch, capsys):
    method = Method("absent", "custom", "no_such_trainer_module", (), "not installed")
    monkeypatch.setitem(METHODS, "absent", method)
    assert main(["train", "absent", "--task", "ToyPickPlace"]) == 2
    assert "no_such_trainer_module" in capsys.readouterr().err


def test_flags_given_after_the_method_win():
    from demo3_agent.config import Demo3Config
    from demo3_agent.train import build_parser
    from stagegym.dataclass_cli import parse_config

    argv = train_cli.trainer_argv(METHODS["demo3"], ["--task", "ToyPickPlace", "--mode", "modem"])
    assert argv[:2] == ["--mode", "demo3"]
    assert parse_config(build_parser(), Demo3Config, argv)[0].mode == "modem"
