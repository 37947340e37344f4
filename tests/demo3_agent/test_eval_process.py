"""Phase 2's evaluations in a process of their own (``--eval-process``): the same run as
with them in the training process, a resume, and an evaluation that fails there."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tiny_agent import TINY  # tests/demo3_agent is on sys.path (pytest prepend import mode)

from demo3_agent.agent import Demo3Agent
from demo3_agent.config import Demo3Config
from demo3_agent.evaluator import EvaluationProcess
from demo3_agent.train import main
from demo3_agent.trainer import agent_obs_shapes
from stagegym import training

# DEMO3 with its learned reward scored at each evaluation: every file an evaluation writes
DEMO3 = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()] + [
    "--mode=demo3", "--obs=state", "--bc-steps=20", "--bc-eval-every=20", "--disc-gate=0",
    "--seed-steps=100", "--seed-burst=false", "--utd=0.5", "--reward-quality-episodes=1",
    "--eval-episodes=2", "--eval-every=100", "--checkpoint-every=100", "--save-video=false",
    "--no-progress",
]  # fmt: skip


def _run(tmp_path: Path, name: str, *args: str) -> Path:
    assert main([*DEMO3, f"--run-dir={tmp_path}", f"--run-name={name}", *args]) == 0
    return tmp_path / name


def _steps(log: Path) -> list[int]:
    return [int(line.split(",")[0]) for line in log.read_text().splitlines()[1:]]


def _curve(run: Path) -> list[dict]:
    return json.loads((run / "results.json").read_text())["curve"]


def test_evaluations_in_their_own_process_give_the_same_run(tmp_path: Path) -> None:
    here = _run(tmp_path, "here", "--steps=300")
    apart = _run(tmp_path, "apart", "--steps=300", "--eval-process=true")
    assert [p["step"] for p in _curve(apart)] == [100, 200, 300]
    assert _curve(apart) == _curve(here)  # success, stages, returns, reward-quality figures
    for log in ("eval.csv", "reward.csv", "train.csv"):
        assert (apart / log).read_bytes() == (here / log).read_bytes(), log
    for step in (100, 200, 300):
        assert (apart / f"learned_reward_{step}.png").exists()
    _run(tmp_path, "apart", "--steps=400", "--eval-process=true", "--resume")
    assert [p["step"] for p in _curve(apart)] == [100, 200, 300, 400]
    assert _steps(apart / "eval.csv") == _steps(apart / "reward.csv") == [100, 200, 300, 400]


@pytest.fixture
def agent_cfg() -> Demo3Config:
    return Demo3Config(**TINY, mode="demo3", obs="state", eval_episodes=1, save_video=False)


def test_an_evaluation_that_fails_in_its_process_is_raised_with_its_traceback(
    tmp_path: Path, agent_cfg: Demo3Config
) -> None:
    env = training.make_env(agent_cfg)
    shapes, actions = agent_obs_shapes(env, agent_cfg), env.action_space.shape[0]
    env.close()
    evaluations = EvaluationProcess(agent_cfg, tmp_path, shapes, actions, 2, demo=None)
    try:
        wider = Demo3Config(**{**TINY, "mlp_dim": 96}, mode="demo3", obs="state")
        other = Demo3Agent(wider, shapes, actions, 2)  # not the agent it evaluates
        evaluations.submit(other, 100, {})
        with pytest.raises(RuntimeError, match="still under way"):
            evaluations.submit(other, 200, {})
        with pytest.raises(RuntimeError, match=r"(?s)at step 100 failed in its process:.*size"):
            evaluations.collect()
        assert evaluations.pending is None
        evaluations._process.kill()
        with pytest.raises(RuntimeError, match="process died before the evaluation at step 200"):
            evaluations.submit(other, 200, {})
    finally:
        evaluations.close()
