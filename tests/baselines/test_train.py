"""SB3 baselines on the built-in toy task: results, resume, determinism, learned reward, CLI.

Real SAC/PPO runs of a few hundred steps (state observations, one CPU thread), so that
every path (evaluation, checkpoint, resume, the reward wrapper) runs end to end.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.save_util import load_from_pkl

from stagegym import devices
from stagegym.baselines.buffers import DemoMixReplayBuffer
from stagegym.baselines.config import BaselineConfig
from stagegym.baselines.train import build_parser, main, train
from stagegym.dataclass_cli import field_docs
from stagegym.errors import UnknownTaskError
from stagegym.evaluation import read_results

TOY = "ToyPickPlace"


def _cfg(tmp: Path, **overrides) -> BaselineConfig:
    base = dict(
        task=TOY,
        obs="state",
        steps=400,
        eval_every=200,
        eval_episodes=2,
        learning_starts=100,
        n_steps=200,
        batch_size=50,
        device="cpu",
        threads=1,
        run_dir=str(tmp),
        run_name="run",
    )
    base.update(overrides)
    return BaselineConfig(**base)


def _rows(run: Path) -> list[dict[str, str]]:
    with open(run / "progress.csv") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[BaselineConfig, dict]:
    cfg = _cfg(tmp_path_factory.mktemp("sac"))
    return cfg, train(cfg, progress=False)


def test_sac_writes_results_and_checkpoint(sac_run):
    cfg, results = sac_run
    run = Path(cfg.run_dir) / cfg.name
    stored = read_results(run)
    assert stored["method"] == "sac" and stored["task"] == "StageGym/ToyPickPlace-v0"
    assert [p["step"] for p in stored["curve"]] == [200, 400]
    assert stored["complete"] and stored["steps"] == stored["budget"] == 400
    assert len(stored["final"]["successes"]) == 2
    assert stored["device"] == "cpu (1 thread)" and stored["hours_per_100k"] > 0
    assert stored["config"]["algo"] == "sac"
    assert stored == results
    for name in ("model.zip", "replay_buffer.pkl", "state.json"):
        assert (run / "checkpoint" / name).exists()
    assert (run / "success.png").exists() and any((run / "tb").iterdir())
    columns = _rows(run)[0].keys()
    for key in ("eval/success_rate", "eval/max_stage", "eval/return", "train/episode_success"):
        assert key in columns
    # the checkpoint is taken after SAC stored the evaluated step's transition
    assert load_from_pkl(run / "checkpoint" / "replay_buffer.pkl").size() == 400


def test_resume_after_budget_increase(sac_run):
    cfg, first = sac_run
    run = Path(cfg.run_dir) / cfg.name
    with pytest.raises(FileExistsError, match=re.escape(str(run))):
        train(cfg, progress=False)
    assert train(cfg, resume=True, progress=False) == first  # complete: returned as is
    # a run from before demos_in_buffer existed: the field missing is its default
    config = json.loads((run / "config.json").read_text())
    del config["demos_in_buffer"], config["demo_ratio"]
    (run / "config.json").write_text(json.dumps(config))
    longer = dataclasses.replace(cfg, steps=700)
    results = train(longer, resume=True, progress=False)
    assert [p["step"] for p in results["curve"]] == [200, 400, 600, 700]
    assert results["curve"][:2] == first["curve"]
    assert results["complete"] and results["steps"] == results["budget"] == 700
    # the replay buffer grew to the new budget and kept the first 400 transitions
    buffer = load_from_pkl(run / "checkpoint" / "replay_buffer.pkl")
    assert buffer.buffer_size == 700 and buffer.size() == 700
    logged = [int(float(r["time/total_timesteps"])) for r in _rows(run) if r["eval/return"]]
    assert logged == [200, 400, 600, 700]  # the earlier CSV rows survive the resume
    with pytest.raises(ValueError, match="algo was 'sac', now 'ppo'"):
        train(dataclasses.replace(longer, algo="ppo", steps=800), resume=True, progress=False)


def test_ppo_stops_at_budget(tmp_path):
    results = train(_cfg(tmp_path, algo="ppo", steps=300, eval_every=150), progress=False)
    assert results["method"] == "ppo"
    assert [p["step"] for p in results["curve"]] == [150, 300]
    assert results["complete"] and results["steps"] == 300  # not the next rollout's end
    assert (tmp_path / "run" / "checkpoint" / "model.zip").exists()
    more = train(_cfg(tmp_path, algo="ppo", steps=450, eval_every=150), resume=True, progress=False)
    assert [p["step"] for p in more["curve"]] == [150, 300, 450] and more["steps"] == 450


def test_same_seed_same_run(tmp_path):
    runs = []
    for name in ("a", "b"):
        cfg = _cfg(tmp_path, steps=300, eval_every=150, run_name=name, seed=7)
        results = train(cfg, progress=False)
        losses = [
            (r["train/actor_loss"], r["train/critic_loss"], r["train/ent_coef"])
            for r in _rows(tmp_path / name)
        ]
        runs.append((results["curve"], losses))
    assert runs[0] == runs[1]
    assert any(loss[0] for loss in runs[0][1])  # SAC did update: the losses are compared


def test_sac_on_learned_reward(tmp_path):
    cfg = _cfg(tmp_path, learned_reward=True, steps=300, eval_every=150, num_demos=3)
    results = train(cfg, progress=False)
    assert results["method"] == "sac+reward" and results["complete"]
    rows = [r for r in _rows(tmp_path / "run") if r.get("reward/updates")]
    assert int(float(rows[-1]["reward/updates"])) > 0
    assert "reward/loss" in rows[-1] and rows[-1]["reward/learned_term"]
    assert (tmp_path / "run" / "checkpoint" / "reward.pt").exists()
    # resumed, the reward learner goes on from its checkpoint instead of starting over
    train(dataclasses.replace(cfg, steps=450), resume=True, progress=False)
    logged = _rows(tmp_path / "run")
    updates = [int(float(r["reward/updates"])) for r in logged if r.get("reward/updates")]
    assert updates == sorted(updates) and updates[-1] > updates[len(rows) - 1]


def test_sac_with_demos_in_buffer_and_resume(tmp_path):
    cfg = _cfg(tmp_path, demos_in_buffer=True, steps=200, eval_every=100, num_demos=3)
    assert cfg.name == "run" and dataclasses.replace(cfg, run_name="").name == (
        "ToyPickPlace-sac+demos-s1"
    )
    results = train(cfg, progress=False)
    assert results["method"] == "sac+demos" and results["demos_in_buffer"]
    assert results["complete"] and [p["step"] for p in results["curve"]] == [100, 200]
    assert read_results(tmp_path / "run")["config"]["demo_ratio"] == 0.5
    run = tmp_path / "run"
    buffer = load_from_pkl(run / "checkpoint" / "replay_buffer.pkl")
    assert isinstance(buffer, DemoMixReplayBuffer) and buffer.size() == 200
    assert buffer.demo_size == 300  # 3 demos of 100 steps, saved with the checkpoint
    # resumed with a raised budget: the online part grows, the demos come back with it
    more = train(dataclasses.replace(cfg, steps=300), resume=True, progress=False)
    assert [p["step"] for p in more["curve"]] == [100, 200, 300] and more["complete"]
    buffer = load_from_pkl(run / "checkpoint" / "replay_buffer.pkl")
    assert buffer.buffer_size == buffer.size() == 300 and buffer.demo_size == 300
    with pytest.raises(ValueError, match="demos_in_buffer was True, now False"):
        train(dataclasses.replace(cfg, demos_in_buffer=False, steps=600), resume=True,
              progress=False)  # fmt: skip


def test_demos_reloaded_when_the_buffer_is_not_saved(tmp_path, monkeypatch):
    import stagegym.baselines.train as train_module

    attached = []

    def spy(model, *args):
        original(model, *args)
        attached.append(model.replay_buffer.demo_size)

    original = train_module._attach_demos
    monkeypatch.setattr(train_module, "_attach_demos", spy)
    cfg = _cfg(tmp_path, demos_in_buffer=True, save_replay_buffer=False, steps=150,
               eval_every=150, eval_episodes=1, num_demos=1)  # fmt: skip
    train(cfg, progress=False)
    assert not (tmp_path / "run" / "checkpoint" / "replay_buffer.pkl").exists()
    results = train(dataclasses.replace(cfg, steps=200), resume=True, progress=False)
    assert results["method"] == "sac+demos" and results["steps"] == 200
    assert attached == [100, 100]  # the resumed run's fresh buffer got the demo again


def test_sac_with_demos_on_learned_reward(tmp_path):
    cfg = _cfg(tmp_path, demos_in_buffer=True, learned_reward=True, steps=300,
               eval_every=300, num_demos=2)  # fmt: skip
    results = train(cfg, progress=False)
    assert results["method"] == "sac+demos+reward" and results["complete"]
    buffer = load_from_pkl(tmp_path / "run" / "checkpoint" / "replay_buffer.pkl")
    rewards, stages = buffer.demo_buffer.rewards[:, 0], buffer.demo_stage_rewards
    # relabelled with the learner's dense reward: r + beta * tanh(...), within beta of r
    assert not np.array_equal(rewards, stages)
    assert np.all(np.abs(rewards - stages) <= cfg.beta + 1e-6)


def test_bad_config_errors():
    with pytest.raises(ValueError, match="algo must be one of"):
        BaselineConfig(algo="dqn")
    with pytest.raises(ValueError, match="obs must be"):
        BaselineConfig(obs="pixels")
    with pytest.raises(UnknownTaskError, match="NoSuchTask"):
        BaselineConfig(task="NoSuchTask")
    with pytest.raises(ValueError, match="NatureCNN needs images of at least 36"):
        BaselineConfig(task=TOY, image_size=32)
    with pytest.raises(SystemExit):
        main(["--learned-reward", "maybe"])
    with pytest.raises(SystemExit):
        main(["--steps", "many"])
    with pytest.raises(SystemExit):
        main(["--algo", "dqn"])
    with pytest.raises(ValueError, match="demos_in_buffer needs algo='sac'"):
        BaselineConfig(task=TOY, algo="ppo", demos_in_buffer=True)
    with pytest.raises(ValueError, match="demo_ratio must be in \\(0, 1\\)"):
        BaselineConfig(task=TOY, demos_in_buffer=True, demo_ratio=1.0)
    with pytest.raises(SystemExit):
        main(["--algo", "ppo", "--demos-in-buffer", "true"])
    assert BaselineConfig(task=TOY, net_arch="32,32").algo_net_arch == [32, 32]


def test_ppo_refuses_a_budget_shorter_than_one_rollout(capsys):
    with pytest.raises(ValueError, match=r"n_steps=2048 .* steps=2000: .*without one update"):
        BaselineConfig(task=TOY, algo="ppo", steps=2000)
    assert BaselineConfig(task=TOY, algo="ppo", steps=2000, n_steps=2000).n_steps == 2000
    assert BaselineConfig(task=TOY, algo="sac", steps=2000).steps == 2000  # SAC has no rollouts
    with pytest.raises(SystemExit):
        main(["--algo", "ppo", "--task", TOY, "--steps", "2000"])
    assert "--n-steps 2000 or less" in capsys.readouterr().err


def test_help_comes_from_field_docstrings():
    text = " ".join(build_parser().format_help().split())
    docs = field_docs(BaselineConfig)
    assert {f.name for f in dataclasses.fields(BaselineConfig)} == set(docs)
    assert docs["steps"] in text and "--learned-reward" in text and "--resume" in text
    assert "--demos-in-buffer" in text and "--demo-ratio" in text


def test_cli_contract_of_the_harness(tmp_path):
    """The harness's exact command line (image observations, the defaults otherwise)."""
    command = [sys.executable, "-m", "stagegym.baselines.train", "--algo", "sac",
               "--learned-reward", "false", "--task", TOY, "--seed", "2", "--steps", "200",
               "--run-dir", str(tmp_path), "--run-name", "cli", "--eval-every", "100",
               "--eval-episodes", "1", "--no-progress"]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "final success rate" in done.stdout and "h per 100k steps on" in done.stdout
    results = read_results(tmp_path / "cli")
    assert results["complete"] and [p["step"] for p in results["curve"]] == [100, 200]
    assert results["config"]["obs"] == "rgb"
    assert (tmp_path / "cli" / "videos" / "eval_200.mp4").exists()


def test_import_stays_light():
    code = (
        "import sys, stagegym, stagegym.baselines; "
        "heavy = [m for m in ('torch', 'stable_baselines3') if m in sys.modules]; "
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_ctrl_c_is_one_line_with_the_command_that_resumes(tmp_path, monkeypatch, capsys):
    """Also through ``stagegym train``: the hint repeats the command that was typed."""
    import shlex

    from stagegym.baselines.train import EvalCheckpointCallback
    from stagegym.cli import main as stagegym_main

    def interrupted(self):
        if self.num_timesteps >= 50:
            raise KeyboardInterrupt
        return True

    monkeypatch.setattr(EvalCheckpointCallback, "_on_step", interrupted)
    flags = ["--task", TOY, "--obs", "state", "--steps", "200", "--device", "cpu",
             "--threads", "1", f"--run-dir={tmp_path}", "--run-name", "run"]  # fmt: skip
    for command, prog in (
        (["stagegym", "train", "sac", *flags], "python -m stagegym.baselines.train"),
        (["python", "-m", "stagegym.baselines.train", *flags], None),
    ):
        code = stagegym_main(command[1:]) if prog else main(command[3:])
        assert code == 130
        # the progress bar's line (redrawn with "\r", closed where it stopped), the message's
        lines = capsys.readouterr().err.strip().split("\n")
        assert len(lines) == 2 and lines[0].startswith("sac ToyPickPlace:"), lines
        said, again = lines[1].split(" with: ")
        assert said == (
            "python -m stagegym.baselines.train: stopped by Ctrl-C; resume the run in "
            f"{tmp_path / 'run'}"
        )
        assert shlex.split(again) == [*command, "--resume"]
        command.append("--resume")  # the next round resumes the run


def test_resume_with_no_run_there_says_so_and_starts_one(tmp_path, capsys):
    flags = ["--task", TOY, "--obs", "state", "--steps", "100", "--learning-starts", "100",
             "--eval-every", "100", "--eval-episodes", "1", "--device", "cpu", "--threads",
             "1", f"--run-dir={tmp_path}", "--run-name", "run", "--no-progress"]  # fmt: skip
    assert main([*flags, "--resume"]) == 0
    assert capsys.readouterr().err.strip().splitlines() == [
        f"python -m stagegym.baselines.train: warning: --resume: no run in {tmp_path / 'run'} "
        "to resume (no checkpoint); starting a new one"
    ]
    assert read_results(tmp_path / "run")["complete"]


def test_the_trainer_keeps_freed_memory_on_cpu_unless_told_not_to(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(devices, "keep_freed_memory", lambda: calls.append(1) or True)
    for keep in (True, False):
        cfg = _cfg(tmp_path, steps=200, eval_every=200, eval_episodes=1, keep_freed_memory=keep,
                   run_name=f"keep-{keep}")  # fmt: skip
        train(cfg, progress=False)
    assert calls == [1]
