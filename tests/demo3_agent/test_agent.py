"""The DEMO3 agent on the built-in task: maths, acting, updates, BC, a whole tiny run, resume."""

from __future__ import annotations

import copy
import json
import warnings

import numpy as np
import pytest
import torch
from tiny_agent import TINY  # tests/demo3_agent is on sys.path (pytest prepend import mode)

from demo3_agent import layers
from demo3_agent import trainer as trainer_module
from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer
from demo3_agent.config import SIZE_PRESETS, Demo3Config, horizon_discount
from demo3_agent.math import soft_ce, two_hot, two_hot_inv
from demo3_agent.train import main, train
from demo3_agent.trainer import agent_obs_shapes, evaluate
from stagegym import devices, training
from stagegym.errors import RunWarning


def _episode(rng: np.random.Generator, shapes: dict) -> dict:
    obs = {
        k: rng.integers(0, 255, (21, *s), dtype=np.uint8)
        if k.startswith("rgb_")
        else rng.normal(size=(21, *s)).astype(np.float32)
        for k, s in shapes.items()
    }
    rewards = np.r_[np.zeros(8), np.ones(8), 2 * np.ones(4)]
    return {"obs": obs, "action": rng.uniform(-1, 1, (20, 3)).astype(np.float32), "reward": rewards}


def test_two_hot_round_trip_and_soft_ce() -> None:
    x = torch.linspace(-50, 50, 11).unsqueeze(-1)
    dist = two_hot(x, -10, 10, 101)
    assert torch.allclose(dist.sum(-1), torch.ones(11))
    assert torch.allclose(two_hot_inv(torch.log(dist + 1e-12), -10, 10), x, rtol=1e-3, atol=1e-3)
    logits = torch.zeros(11, 101, requires_grad=True)
    soft_ce(logits, x, -10, 10).mean().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


@pytest.mark.parametrize("shapes", [{"state": (10,)}, {"rgb_top": (64, 64, 3), "proprio": (5,)}])
def test_update_changes_the_model_and_reports_namespaced_losses(shapes: dict) -> None:
    torch.manual_seed(0)
    agent = Demo3Agent(Demo3Config(**TINY), shapes, action_dim=3, num_stages=2)
    buf = EpisodeBuffer(1000, seed=0)
    rng = np.random.default_rng(0)
    buf.extend(_episode(rng, shapes) for _ in range(3))
    before = [p.detach().clone() for p in agent.model.parameters()]
    metrics = agent.update(buf.sample(16, 3))
    assert all(k.startswith("train/") for k in metrics)
    assert np.isfinite(list(metrics.values())).all()
    assert metrics["train/disc_loss"] > 0
    changed = sum(
        not torch.equal(a, b) for a, b in zip(before, agent.model.parameters(), strict=True)
    )
    assert changed > len(before) // 2
    obs = {k: v[0] for k, v in _episode(rng, shapes)["obs"].items()}
    action = agent.act(obs, t0=True)
    assert action.shape == (3,) and np.abs(action).max() <= 1


def test_optimizers_use_the_fused_adam_step_and_match_the_looped_one() -> None:
    torch.manual_seed(0)
    shapes = {"state": (10,)}
    agent = Demo3Agent(Demo3Config(**TINY), shapes, action_dim=3, num_stages=2)
    for optim in (agent.optim, agent.pi_optim, agent.bc_optim):
        assert optim.defaults["fused"], optim
    # the same update as PyTorch's per-tensor loop, to rounding
    looped = copy.deepcopy(agent)
    for optim in (looped.optim, looped.pi_optim, looped.bc_optim):
        for group in optim.param_groups:
            group["fused"] = None
    buf = EpisodeBuffer(1000, seed=0)
    buf.extend(_episode(np.random.default_rng(0), shapes) for _ in range(3))
    batch = buf.sample(16, 3)
    for learner in (agent, looped):
        torch.manual_seed(1)
        learner.update(batch)
    for mine, theirs in zip(agent.model.parameters(), looped.model.parameters(), strict=True):
        torch.testing.assert_close(mine, theirs, rtol=1e-5, atol=1e-6)


def test_bc_fits_demo_actions() -> None:
    torch.manual_seed(0)
    cfg = Demo3Config(**{**TINY, "bc_lr": 3e-3})
    agent = Demo3Agent(cfg, {"state": (10,)}, action_dim=3, num_stages=2)
    rng = np.random.default_rng(1)
    states = rng.normal(size=(201, 10)).astype(np.float32)
    actions = np.tanh(states[:-1, :3] * 2).astype(np.float32)  # a deterministic expert
    buf = EpisodeBuffer(1000, seed=0)
    buf.add({"obs": {"state": states}, "action": actions, "reward": np.zeros(200)})
    first = agent.bc_update(buf.sample(64, 1))["bc/loss"]
    for _ in range(300):
        last = agent.bc_update(buf.sample(64, 1))["bc/loss"]
    assert last < first - 1.0
    agent.freeze_bc_policy()
    predicted = np.stack([agent.act({"state": s}, use_bc=True) for s in states[:50]])
    assert np.abs(predicted - actions[:50]).mean() < 0.25


def test_learned_reward_is_non_zero_after_training() -> None:
    torch.manual_seed(0)
    agent = Demo3Agent(Demo3Config(**TINY), {"state": (10,)}, action_dim=3, num_stages=2)
    rng = np.random.default_rng(2)
    buf = EpisodeBuffer(1000, seed=0)
    buf.extend(_episode(rng, {"state": (10,)}) for _ in range(4))
    for _ in range(20):
        agent.update(buf.sample(16, 3))
    ep = _episode(rng, {"state": (10,)})
    dense = agent.learned_reward({"state": ep["obs"]["state"][1:]}, ep["reward"])
    learned = dense - ep["reward"]
    assert np.abs(learned[ep["reward"] < 2]).max() > 1e-3
    assert np.all(np.abs(learned) <= 1 / 3 + 1e-6) and np.all(learned[ep["reward"] == 2] == 0)


@pytest.mark.parametrize("stages", [None, 2])
def test_tiny_run_on_the_three_stage_built_in_task(tmp_path, stages: int | None) -> None:
    """ToyStack (3 stages, 150 steps): BC on its shipped demos, seeding, updates and an
    evaluation; the simulator-dependent defaults are the built-in task's. At ``--stages 2``
    (the granularity ablation) the agent has 2 stages and the demos are relabelled."""
    args = [f"--{k.replace('_', '-')}={v}" for k, v in {**TINY, "task": "ToyStack"}.items()]
    if stages is not None:
        args.append(f"--stages={stages}")
    assert main([*args, "--obs=state", "--bc-steps=20", "--bc-eval-every=20",
                 "--eval-episodes=1", "--eval-every=150", "--checkpoint-every=150",
                 "--seed-steps=100", "--steps=150", f"--run-dir={tmp_path}", "--run-name=stack",
                 "--no-progress"]) == 0  # fmt: skip
    results = json.loads((tmp_path / "stack" / "results.json").read_text())
    assert results["task"] == "StageGym/ToyStack-v0" and results["steps"] == 150
    assert 0 <= results["final"]["max_stage"] <= (stages or 3)
    config = json.loads((tmp_path / "stack" / "config.json").read_text())
    config = config.get("config", config)
    assert (config["anneal_steps"], config["mppi_prior_std"]) == (5_000, 0.5)
    header = (tmp_path / "stack" / "reward.csv").read_text().splitlines()[0].split(",")
    for where in ("reward/quality/", "reward/planner_quality/"):  # held out, planner's states
        columns = [c for c in header if c.startswith(where) and c.endswith("pooled_rho")]
        assert len(columns) == (stages or 3) + 1  # per stage below success + mean


def test_tiny_run_end_to_end_and_resume(tmp_path, capsys) -> None:
    args = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]
    common = [*args, "--obs=state", "--bc-steps=40", "--bc-eval-every=20", "--eval-episodes=1",
              "--eval-every=100", "--checkpoint-every=100", "--seed-steps=50",
              f"--run-dir={tmp_path}", "--run-name=toy", "--no-progress"]  # fmt: skip
    assert main([*common, "--steps=100"]) == 0
    run = tmp_path / "toy"
    results = json.loads((run / "results.json").read_text())
    assert results["steps"] == 100 and results["final"]["success_rate"] >= 0
    assert (run / "eval.csv").exists() and (run / "train.csv").exists()
    assert "reward/quality/stage0/pooled_rho" in (run / "reward.csv").read_text()
    assert "reward/planner_quality/stage0/auc" in (run / "reward.csv").read_text()
    for figures in ("reward_quality", "planner_reward_quality"):
        assert set(results["final"][figures]) == {"pooled_rho", "auc"}
    assert (run / "learned_reward_100.png").exists() and (run / "success.png").exists()
    assert len(list((run / "episodes").glob("episode_*.npz"))) == 1
    listed = capsys.readouterr().out.splitlines()[-1]  # only what the run wrote: no videos/
    written = "success.png, results.json, train.csv, eval.csv, bc.csv, reward.csv, tb/"
    assert listed == f"results in {run}: {written}"
    assert main([*common, "--steps=200"]) == 1  # the CLI's error, not a traceback
    assert f"error: {run} holds an earlier run: pass --resume" in capsys.readouterr().err
    with pytest.raises(FileExistsError, match="--resume"):
        train(Demo3Config(**{**TINY, "run_dir": str(tmp_path), "run_name": "toy"}))
    # a resume that would change what the run is: refused, naming the fields, run untouched
    assert main([*common, "--steps=200", "--resume", "--anneal-steps=100", "--beta=0.2"]) == 1
    err = capsys.readouterr().err
    assert f"error: --resume: {run} holds a different run: " in err
    assert "beta was 0.3333333333333333, now 0.2, alpha0 was 0.0002, now 0.01, " in err
    assert "anneal_steps was 5000, now 100" in err
    assert json.loads((run / "config.json").read_text())["anneal_steps"] == 5000
    assert main([*common, "--steps=200", "--resume", "--threads=1"]) == 0  # budget, hardware
    results = json.loads((run / "results.json").read_text())
    assert results["steps"] == 200 and len(results["curve"]) == 2
    assert len(list((run / "episodes").glob("episode_*.npz"))) == 2


def test_the_trainer_keeps_freed_memory_on_cpu_unless_told_not_to(tmp_path, monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(devices, "keep_freed_memory", lambda: calls.append(1) or True)
    for keep in (True, False):
        cfg = Demo3Config(**TINY, obs="state", keep_freed_memory=keep)
        trainer_module.Trainer(cfg, tmp_path / str(keep), progress=False)
    assert calls == [1]


def test_modes_set_the_ablation_switches() -> None:
    assert (Demo3Config(mode="modem").learned_reward, Demo3Config(mode="modem").pretrain) == (
        False,
        True,
    )
    with pytest.raises(ValueError, match="beta"):
        Demo3Config(beta=0.5)
    with pytest.raises(ValueError, match="mode"):
        Demo3Config(mode="sac")
    assert train is not None


def test_discount_follows_the_task_horizon() -> None:
    """TD-MPC2's rule clip((T/5 - 1) / (T/5), 0.95, 0.995) of the task's episode length T."""
    assert Demo3Config(**TINY).effective_discount == 0.95  # ToyPickPlace: 100 steps
    kitchen = Demo3Config(**{**TINY, "task": "StageGym/FrankaKitchen-v0"})  # 280 steps
    assert kitchen.effective_discount == pytest.approx(55 / 56)
    assert (
        Demo3Agent(kitchen, {"state": (10,)}, 3, num_stages=4).discount
        == kitchen.effective_discount
    )
    stack = Demo3Config(**{**TINY, "task": "StageGym/ToyStack-v0"})  # 150 steps
    assert stack.effective_discount == pytest.approx(29 / 30)
    assert horizon_discount(10) == 0.95 and horizon_discount(10**6) == 0.995
    assert Demo3Config(**{**TINY, "discount": 0.9}).effective_discount == 0.9  # explicit


@pytest.mark.parametrize(
    ("shapes", "schedule"),
    [({"state": (10,)}, "stagegym"), ({"state": (10,)}, "paper"),
     ({"rgb_top": (64, 64, 3), "proprio": (5,)}, "stagegym")],
)  # fmt: skip
def test_one_discriminator_pass_gives_the_loss_and_reward_logits_of_two(
    shapes: dict, schedule: str
) -> None:
    torch.manual_seed(0)
    agent = Demo3Agent(Demo3Config(**TINY, schedule=schedule), shapes, 3, num_stages=2)
    m, rng = agent.model, np.random.default_rng(0)
    buf = EpisodeBuffer(1000, seed=0)
    buf.extend(_episode(rng, shapes) for _ in range(3))
    data = agent._batch(buf.sample(8, 3))
    obs = {k: data[k][1:] for k in agent.obs_keys}
    stage = data["reward"].long()
    target = data["stage_target"] if "stage_target" in data else data["stage_label"].long()
    with torch.no_grad():
        z = m.encode(obs).float()
    loss, logits = m.disc_loss_and_logits(stage, target, z, obs)
    torch.testing.assert_close(loss, m.disc_loss(stage, target, z, obs))
    torch.testing.assert_close(logits, m.disc_logits(stage, z, obs))
    assert logits.shape == stage.shape and not logits.requires_grad
    loss.backward()  # the loss keeps its graph


def _reward_targets(
    agent: Demo3Agent, batch: dict
) -> tuple[dict, torch.Tensor, dict, torch.Tensor]:
    """The update's tensors of ``batch``, its reached latents and observations, and the
    reward targets the update would learn from (no discriminator batch)."""
    data = agent._batch(batch)
    obs = {k: data[k] for k in agent.obs_keys}
    next_obs = {k: v[1:] for k, v in obs.items()}
    z0, next_z, disc_z = agent._encode(obs, next_obs, {})
    gated = torch.tensor(True)  # the tests' configs gate at 0 updates
    _, target = agent._learned_reward(data, {}, {}, disc_z, z0, next_z, next_obs, gated)
    return data, next_z, next_obs, target


@pytest.mark.parametrize("disc_input", ["obs", "latent"])
def test_potential_shaping_targets_the_term_of_the_state_reached_minus_the_state_left(
    disc_input: str,
) -> None:
    torch.manual_seed(0)
    cfg = Demo3Config(**TINY, term_shaping="potential", disc_input=disc_input, disc_gate=0)
    agent = Demo3Agent(cfg, {"state": (10,)}, 3, num_stages=2)
    rng = np.random.default_rng(0)
    buf = EpisodeBuffer(1000, seed=0)
    buf.extend(_episode(rng, {"state": (10,)}) for _ in range(3))
    batch = buf.sample(16, 3)
    data, _, _, target = _reward_targets(agent, batch)

    # the term of every state of the slices, each at the stage it is in
    states = torch.as_tensor(batch["state"]).transpose(0, 1)
    stage_of = torch.cat([torch.as_tensor(batch["stage_before"])[None], data["reward"]]).long()
    term = torch.stack([
        torch.as_tensor(agent.learned_term({"state": states[t].numpy()}, stage_of[t].numpy()))
        for t in range(4)
    ]) * cfg.beta  # fmt: skip
    expected = data["reward"] + agent.discount * term[1:] - term[:-1]
    torch.testing.assert_close(target, expected.float(), rtol=1e-4, atol=1e-5)
    assert not torch.allclose(term, torch.zeros_like(term))
    # each slice leaves the stage its first state was reached with (0 after a reset)
    for row, first_state in enumerate(batch["state"][:, 0]):
        episode = next(e for e in buf._episodes if (e["obs"]["state"] == first_state).all(1).any())
        start = int(np.flatnonzero((episode["obs"]["state"] == first_state).all(1))[0])
        assert batch["stage_before"][row] == (episode["reward"][start - 1] if start else 0.0)


@pytest.mark.parametrize("disc_input", ["obs", "latent"])
def test_a_lagging_copy_of_the_discriminators_scores_the_term_and_follows_at_its_rate(
    disc_input: str,
) -> None:
    torch.manual_seed(0)
    cfg = Demo3Config(**TINY, term_tau=0.25, disc_input=disc_input, disc_gate=0)
    agent = Demo3Agent(cfg, {"state": (10,)}, 3, num_stages=2)
    m = agent.model
    trained = [*m.discriminators.parameters(), *(m.disc_encoder or torch.nn.Module()).parameters()]
    lagging = [*m.term_discriminators.parameters(),
               *(m.term_disc_encoder or torch.nn.Module()).parameters()]  # fmt: skip
    assert len(trained) == len(lagging) and not any(p.requires_grad for p in lagging)
    rng = np.random.default_rng(0)
    buf = EpisodeBuffer(1000, seed=0)
    buf.extend(_episode(rng, {"state": (10,)}) for _ in range(3))
    if m.disc_encoder is not None:
        m.disc_encoder.update_normalizer({"state": rng.normal(3.0, 2.0, (50, 10))})
    before = [p.detach().clone() for p in trained]
    lagging_before = [tp.detach().clone() for tp in lagging]
    agent.update(buf.sample(16, 3))
    for tp0, p, tp in zip(lagging_before, trained, lagging, strict=True):
        torch.testing.assert_close(tp, tp0 + 0.25 * (p.detach() - tp0))
    assert any(not torch.equal(p0, p) for p0, p in zip(before, trained, strict=True))
    if m.disc_encoder is not None:  # input statistics are shared outright
        for b, tb in zip(m.disc_encoder.buffers(), m.term_disc_encoder.buffers(), strict=True):
            torch.testing.assert_close(tb, b)

    # the reward targets (and the term plots and quality scores read) are the copy's
    batch = buf.sample(16, 3)
    data, next_z, next_obs, target = _reward_targets(agent, batch)
    stage = data["reward"].long()
    with torch.no_grad():
        lagging_term = torch.tanh(m.term_logits(stage, next_z, next_obs))
        trained_term = torch.tanh(m.disc_logits(stage, next_z, next_obs))
    expected = data["reward"] + cfg.beta * lagging_term * (stage < 2)
    torch.testing.assert_close(target, expected.float(), rtol=1e-4, atol=1e-5)
    assert not torch.allclose(lagging_term, trained_term)
    states = torch.as_tensor(batch["state"])[:, 1]
    plotted = agent.learned_term({"state": states.numpy()}, data["reward"][0].numpy())
    torch.testing.assert_close(torch.as_tensor(plotted), lagging_term[0], rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("mode", ["tdmpc2", "demo3"])  # mean of 2 random members; min of all
def test_the_compiled_planner_acts_as_the_eager_one(mode: str) -> None:
    """``compile``: the same actions to float rounding, the compilation timed once."""
    actions, agents = [], []
    for compiled in (False, True):
        torch.manual_seed(0)
        cfg = Demo3Config(**{**TINY, "compile": compiled}, obs="state", mode=mode)
        agent = Demo3Agent(cfg, {"state": (10,)}, action_dim=3, num_stages=2)
        obs = {"state": np.linspace(-1, 1, 10, dtype=np.float32)}
        actions.append([agent.act(obs, t0=t == 0) for t in range(3)])
        agents.append(agent)
    np.testing.assert_allclose(actions[1], actions[0], atol=1e-5)
    assert agents[0].compile_seconds is None and agents[1].compile_seconds > 0


def test_a_batched_search_plans_each_row_as_if_alone(monkeypatch) -> None:
    """``act_batch``: each row gets the action ``act`` gives its observation alone, warm
    started from its own last plan unless its step is 0 (the noise set to zero so that the
    search is deterministic: it returns its centre, the prior's or the shifted last plan)."""
    torch.manual_seed(0)
    cfg = Demo3Config(**TINY, obs="state", mppi_prior_init=True, mppi_bc_anchor=False)
    agent = Demo3Agent(cfg, {"state": (10,)}, action_dim=3, num_stages=2)
    monkeypatch.setattr(torch, "randn", lambda *size, **kw: torch.zeros(*size, **kw))
    monkeypatch.setattr(torch, "randn_like", torch.zeros_like)
    obs = np.random.default_rng(0).uniform(-1, 1, (3, 10)).astype(np.float32)
    alone = [[agent.act({"state": row}, t0=True, eval_mode=True),
              agent.act({"state": row}, eval_mode=True)] for row in obs]  # fmt: skip
    batch = {"state": obs}
    first = agent.act_batch(batch, np.zeros(3, np.int64), eval_mode=True)
    second = agent.act_batch(batch, np.ones(3, np.int64), eval_mode=True)
    restarted = agent.act_batch(batch, np.array([1, 0, 1]), eval_mode=True)
    np.testing.assert_allclose(first, [a[0] for a in alone], atol=1e-5)
    np.testing.assert_allclose(second, [a[1] for a in alone], atol=1e-5)
    assert not np.allclose(first, second)  # the warm start moved the centre
    np.testing.assert_allclose(restarted[1], first[1], atol=1e-5)


def test_evaluating_side_by_side_gives_the_one_by_one_results() -> None:
    """The policy prior (deterministic in evaluation) over five episodes, three envs side
    by side against one: the same successes, stages and returns."""
    torch.manual_seed(0)
    cfg = Demo3Config(**TINY, obs="state", eval_episodes=5)
    envs = [training.make_env(cfg) for _ in range(3)]
    agent = Demo3Agent(cfg, agent_obs_shapes(envs[0], cfg), 3, 2)
    one_by_one = evaluate(agent, envs[0], 5, 100, plan=False)
    assert evaluate(agent, envs, 5, 100, plan=False) == one_by_one
    assert cfg.eval_side_by_side == 5  # a built-in task: all of them at once
    assert Demo3Config(task="StageGym/PickPlace-v0").eval_side_by_side == 1  # a simulator


def test_how_a_run_evaluates_does_not_change_how_it_trains(tmp_path) -> None:
    """Two evaluation episodes one at a time against three side by side: the evaluations
    draw from their own stream, so the training losses are the same to the last digit."""
    args = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]
    common = [*args, "--obs=state", "--bc-steps=20", "--bc-eval-every=20", "--steps=200",
              "--eval-every=50", "--seed-steps=50", f"--run-dir={tmp_path}",
              "--no-progress"]  # fmt: skip
    losses = {}
    for name, flags in {"one": ["--eval-side-by-side=1", "--eval-episodes=2"],
                        "three": ["--eval-episodes=3"]}.items():  # fmt: skip
        assert main([*common, *flags, f"--run-name={name}"]) == 0
        losses[name] = (tmp_path / name / "train.csv").read_text()
    assert losses["one"] == losses["three"]
    assert len(losses["one"].splitlines()) > 2


def _updated(
    cfg: Demo3Config, updates: int = 3, num_demo: int = 4
) -> tuple[list[dict], torch.Tensor, Demo3Agent]:
    """``updates`` updates (the first ``num_demo`` rows demo slices) of a fresh agent (seed
    0) on one replay: their metrics, the weights after them and the agent."""
    torch.manual_seed(0)
    agent = Demo3Agent(cfg, {"state": (10,)}, action_dim=3, num_stages=2)
    buf = EpisodeBuffer(1000, seed=0)
    buf.extend(_episode(np.random.default_rng(0), {"state": (10,)}) for _ in range(3))
    metrics = [agent.update(buf.sample(16, 3), num_demo=num_demo) for _ in range(updates)]
    return metrics, torch.cat([p.detach().flatten() for p in agent.model.parameters()]), agent


def test_the_compiled_activations_update_as_the_eager_ones(monkeypatch) -> None:
    """``compile``'s fused Mish kernels in the update: the same losses and weights to float
    rounding after a few updates."""
    monkeypatch.setattr(layers, "_FUSED_MIN_ELEMENTS", 0)  # the tiny model's tensors too
    metrics, weights = [], []
    for compiled in (False, True):
        cfg = Demo3Config(**{**TINY, "compile": compiled}, obs="state")
        updates, after, agent = _updated(cfg, updates=3, num_demo=0)
        fused = [m.fused for m in agent.model.modules() if isinstance(m, layers.Mish)]
        assert fused and all(f == compiled for f in fused)
        metrics.append(updates)
        weights.append(after)
    for eager, fused in zip(*metrics, strict=True):
        assert eager.keys() == fused.keys()
        np.testing.assert_allclose(list(fused.values()), list(eager.values()), rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(weights[1], weights[0], rtol=1e-4, atol=1e-5)


def _without_a_cxx_compiler(fn, **kwargs):
    """``torch.compile`` on a machine without a C++ compiler: the first call fails."""

    def call(*args):
        raise RuntimeError("InvalidCxxCompiler: No working C++ compiler found\nmore")

    return call


def test_a_failed_compilation_warns_and_plans_eagerly(monkeypatch) -> None:
    monkeypatch.setattr(torch, "compile", _without_a_cxx_compiler)
    monkeypatch.setattr(layers, "_FUSED", layers._FusedKernels())  # nothing compiled yet
    monkeypatch.setattr(layers, "_FUSED_MIN_ELEMENTS", 0)  # the tiny model's tensors too
    actions = []
    for compiled in (False, True):
        torch.manual_seed(0)
        cfg = Demo3Config(**{**TINY, "compile": compiled}, obs="state")
        agent = Demo3Agent(cfg, {"state": (10,)}, action_dim=3, num_stages=2)
        obs = {"state": np.zeros(10, np.float32)}
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            actions.append([agent.act(obs, t0=t == 0) for t in range(2)])
        if compiled:
            assert [str(w.message) for w in caught] == [
                "compile: torch.compile of the Mish activations failed (InvalidCxxCompiler: No "
                "working C++ compiler found); running them eagerly (compile=false skips the "
                "attempt)",
                "compile: torch.compile of the planner failed (InvalidCxxCompiler: No working "
                "C++ compiler found); planning eagerly (compile=false skips the attempt)",
            ]
            assert all(issubclass(w.category, RunWarning) for w in caught)
            assert agent.compile_seconds is None
    np.testing.assert_array_equal(actions[1], actions[0])


def test_the_presets_compile_the_planner_except_smoke() -> None:
    compiled = {p: Demo3Config(task="ToyPickPlace", preset=p).compile for p in SIZE_PRESETS}
    assert compiled == {"paper": True, "cpu": True, "smoke": False}
    assert Demo3Config(task="ToyPickPlace", preset="cpu", compile=False).compile is False


def test_the_compiled_update_updates_as_the_eager_one() -> None:
    """``compile_update``: the same losses, weights and Q scale to float rounding after a few
    updates on both sides of the learned reward's gate (the random draws, dropout and
    ensemble members, made where eager makes them)."""
    runs = []
    for compiled in (False, True):
        cfg = Demo3Config(**{**TINY, "compile_update": compiled}, obs="state", disc_gate=2)
        runs.append(_updated(cfg, updates=4))
    (eager, eager_weights, eager_agent), (fused, fused_weights, fused_agent) = runs
    assert eager_agent.update_compile_seconds is None and fused_agent.update_compile_seconds > 0
    for before, after in zip(eager, fused, strict=True):
        assert before.keys() == after.keys()
        np.testing.assert_allclose(
            list(after.values()), list(before.values()), rtol=1e-4, atol=1e-5
        )
    torch.testing.assert_close(fused_weights, eager_weights, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(fused_agent.scale.value, eager_agent.scale.value)


def test_a_failed_update_compilation_warns_and_updates_eagerly(monkeypatch) -> None:
    monkeypatch.setattr(torch, "compile", _without_a_cxx_compiler)
    eager, eager_weights, _ = _updated(Demo3Config(**TINY, obs="state"), updates=2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cfg = Demo3Config(**{**TINY, "compile_update": True}, obs="state")
        metrics, weights, agent = _updated(cfg, updates=2)
    message = (
        "compile_update: torch.compile of the update failed (InvalidCxxCompiler: No working C++ "
        "compiler found); updating eagerly (compile_update=false skips the attempt)"
    )
    # one warning per compiled part (the world model's losses, the policy's), once each
    assert [str(w.message) for w in caught] == [message, message]
    assert all(issubclass(w.category, RunWarning) for w in caught)
    assert agent.update_compile_seconds is None
    assert metrics == eager
    assert torch.equal(weights, eager_weights)


def test_the_cpu_preset_compiles_the_update_from_state_for_long_runs() -> None:
    def compiled(**kwargs: object) -> bool:
        cfg = Demo3Config(task="ToyPickPlace", **{"steps": 10_000, **kwargs})
        return bool(cfg.compile_update)

    assert compiled(preset="cpu")
    assert not compiled(preset="cpu", steps=6_000)  # make run: its compilation would not pay
    assert not compiled(preset="cpu", obs="rgb")
    assert not compiled(preset="cpu", compile=False)
    assert not compiled(preset="paper") and not compiled(preset="smoke")
    assert compiled(preset="smoke", compile_update=True)
