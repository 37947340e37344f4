"""Phase 2's schedule: presets, seeding and the world-model burst, the policy prior's BC term,
the gated learned term, the MPPI warm start, and the prior evaluated beside the planner."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from tiny_agent import TINY  # tests/demo3_agent is on sys.path (pytest prepend import mode)

from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer
from demo3_agent.config import (
    DEFAULT_SIMULATOR,
    SCHEDULES,
    SIMULATOR_DEFAULTS,
    Demo3Config,
    simulator_defaults,
)
from demo3_agent.train import main
from stagegym import UnknownTaskError
from stagegym.specs import TASKS


def _demo_like_episode(rng: np.random.Generator) -> dict:
    """A deterministic 'expert': the action is a fixed function of the state."""
    states = rng.normal(size=(21, 10)).astype(np.float32)
    actions = np.tanh(2 * states[:-1, :3]).astype(np.float32)
    rewards = np.r_[np.zeros(8), np.ones(8), 2 * np.ones(4)]
    return {"obs": {"state": states}, "action": actions, "reward": rewards}


def test_presets_fill_only_the_switches_left_unset() -> None:
    cfg = Demo3Config(task="ToyPickPlace")
    preset = SCHEDULES["stagegym"]
    assert (cfg.seed_policy, cfg.seed_steps, cfg.seed_burst) == ("bc", preset["seed_steps"], True)
    assert cfg.pi_bc_coef == preset["pi_bc_coef"] > 0 and cfg.disc_gate == preset["disc_gate"]
    paper = Demo3Config(task="ToyPickPlace", schedule="paper")
    assert (paper.seed_steps, paper.pi_bc_coef, paper.disc_gate, paper.alpha0) == (0, 0, 0, 5e-5)
    assert Demo3Config(task="ToyPickPlace", schedule="public").seed_steps == 16_000
    assert Demo3Config(task="ToyPickPlace", schedule="paper", pi_bc_coef=2.0).pi_bc_coef == 2.0
    # random seeding (no BC policy) is TD-MPC2's 1000 steps and a burst under every preset
    for schedule in SCHEDULES:
        tdmpc2 = Demo3Config(task="ToyPickPlace", mode="tdmpc2", schedule=schedule)
        assert (tdmpc2.seed_policy, tdmpc2.seed_steps, tdmpc2.seed_burst) == ("random", 1000, True)
        assert not (tdmpc2.mppi_prior_init or tdmpc2.mppi_pessimism or tdmpc2.mppi_eval_mean)
    assert Demo3Config(task="ToyPickPlace", anneal_steps=20_000).alpha0 == pytest.approx(5e-5)
    with pytest.raises(ValueError, match="schedule"):
        Demo3Config(task="ToyPickPlace", schedule="fast")
    with pytest.raises(ValueError, match="needs pretrain"):
        Demo3Config(task="ToyPickPlace", mode="tdmpc2", seed_policy="bc")
    with pytest.raises(ValueError, match="bc_loss"):
        Demo3Config(task="ToyPickPlace", bc_loss="l1")


def test_simulator_defaults_fill_the_schedules_task_entries() -> None:
    """Every ``"task"`` entry of a schedule resolves to the task's simulator's row, or the one
    default for a simulator without a row."""
    backends = {spec.backend for spec in TASKS.values()}
    assert set(SIMULATOR_DEFAULTS) < backends  # at least one simulator takes the default
    for task, spec in TASKS.items():
        row = SIMULATOR_DEFAULTS.get(spec.backend, DEFAULT_SIMULATOR)
        assert simulator_defaults(task) is row
        cfg = Demo3Config(task=task)
        assert (cfg.anneal_steps, cfg.mppi_prior_std, cfg.bc_noise, cfg.bc_loss) == (
            row.anneal_steps, row.mppi_prior_std, row.bc_noise, row.bc_loss)  # fmt: skip
    with pytest.raises(UnknownTaskError):
        simulator_defaults("ToyPickPlac")


def test_prior_std_follows_the_tasks_simulator_unless_told() -> None:
    """MPPI's search width around the prior: 0.05 on the simulators, 0.5 on the built-in
    task; an explicit value wins, and the resolved one is what config.json keeps."""
    for task, std in [("ToyPickPlace", 0.5), ("MetaWorldPickPlace", 0.05), ("PickPlace", 0.05),
                      ("RobosuiteLift", 0.05), ("FetchPickAndPlace", 0.05)]:  # fmt: skip
        assert Demo3Config(task=task).mppi_prior_std == std
    assert Demo3Config(task="ToyPickPlace", mppi_prior_std=0.05).mppi_prior_std == 0.05
    cfg = Demo3Config(task="MetaWorldPickPlace")
    assert Demo3Config.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="mppi_prior_std must be > 0"):
        Demo3Config(task="ToyPickPlace", mppi_prior_std=0.0)


def test_bc_noise_follows_the_tasks_simulator_unless_told() -> None:
    """The noise on the BC policy's phase-2 actions: 0.05 on ManiSkill, 0.3 elsewhere; an
    explicit value wins, the paper's and the public code's schedules add none, and the
    resolved value is what config.json keeps."""
    for task, noise in [("ToyPickPlace", 0.3), ("MetaWorldPickPlace", 0.3), ("PickPlace", 0.05),
                        ("HumanoidPlaceApple", 0.05), ("RobosuiteLift", 0.3)]:  # fmt: skip
        assert Demo3Config(task=task).bc_noise == noise
    assert Demo3Config(task="PickPlace", bc_noise=0.3).bc_noise == 0.3
    assert Demo3Config(task="PickPlace", schedule="paper").bc_noise == 0.0
    cfg = Demo3Config(task="PickPlace")
    assert Demo3Config.from_dict(cfg.to_dict()).bc_noise == 0.05


def test_bc_loss_follows_the_tasks_simulator_unless_told() -> None:
    """Phase 1's loss: MSE on ManiSkill, NLL elsewhere; an explicit value wins, the paper's
    schedule keeps NLL, the public code's MSE."""
    for task, loss in [("ToyPickPlace", "nll"), ("MetaWorldPickPlace", "nll"), ("PickPlace", "mse"),
                       ("StackCube", "mse"), ("RobosuiteLift", "nll")]:  # fmt: skip
        assert Demo3Config(task=task).bc_loss == loss
    assert Demo3Config(task="PickPlace", bc_loss="nll").bc_loss == "nll"
    assert Demo3Config(task="PickPlace", schedule="paper").bc_loss == "nll"
    assert Demo3Config(task="ToyPickPlace", schedule="public").bc_loss == "mse"
    cfg = Demo3Config(task="PickPlace")
    assert Demo3Config.from_dict(cfg.to_dict()).bc_loss == "mse"


def test_annealing_follows_the_tasks_simulator_unless_told() -> None:
    """``stagegym`` and ``public`` anneal linearly over the simulator's horizon (the public
    code's 30k / 20k / 5k, 5k on the built-in task), ``paper`` by alpha0 = 5e-5; an explicit
    ``anneal_steps`` or ``alpha0`` wins."""
    for task, steps in [("ToyPickPlace", 5000), ("MetaWorldPickPlace", 20_000),
                        ("PickPlace", 30_000), ("RobosuiteLift", 5000)]:  # fmt: skip
        for schedule in ("stagegym", "public"):
            cfg = Demo3Config(task=task, schedule=schedule)
            assert (cfg.anneal_steps, cfg.alpha0) == (steps, pytest.approx(1 / steps))
    paper = Demo3Config(task="MetaWorldPickPlace", schedule="paper")
    assert (paper.anneal_steps, paper.alpha0) == (0, 5e-5)
    assert Demo3Config(task="PickPlace", anneal_steps=0).alpha0 == 5e-5  # the alpha0 rule
    assert Demo3Config(task="PickPlace", mode="tdmpc2").anneal_steps == 0  # no BC policy
    told = Demo3Config(task="PickPlace", alpha0=1.0)
    assert (told.anneal_steps, told.alpha0) == (0, 1.0)
    assert Demo3Config(task="PickPlace", alpha0=1.0, anneal_steps=100).alpha0 == 0.01
    # the resolved values are what config.json keeps: a reloaded config is the same run
    assert Demo3Config.from_dict(told.to_dict()) == told
    with pytest.raises(UnknownTaskError, match="ToyPickPlac"):
        Demo3Config(task="ToyPickPlac")
    with pytest.raises(ValueError, match="anneal_steps"):
        Demo3Config(task="ToyPickPlace", anneal_steps=-1)


def test_discriminator_examples_per_class() -> None:
    assert Demo3Config(task="ToyPickPlace", batch_size=128).disc_examples_per_class == 64
    cfg = Demo3Config(task="ToyPickPlace", batch_size=128, disc_per_class=16)
    assert cfg.disc_examples_per_class == 16
    with pytest.raises(ValueError, match="disc_per_class"):
        Demo3Config(task="ToyPickPlace", disc_per_class=-1)


def test_the_prior_bc_term_keeps_the_prior_on_the_demo_actions() -> None:
    """Without the term the prior drifts from the demo actions under Q-maximisation (the
    cause of a planner at 0 % beside a 50 % BC policy); with it, it stays close."""
    rng = np.random.default_rng(0)
    demos = EpisodeBuffer(10**4, seed=0)
    demos.extend(_demo_like_episode(rng) for _ in range(5))
    errors = {}
    for coef in (0.0, 5.0):
        torch.manual_seed(0)
        cfg = Demo3Config(**{**TINY, "batch_size": 32, "pi_bc_coef": coef, "bc_lr": 3e-3})
        agent = Demo3Agent(cfg, {"state": (10,)}, action_dim=3, num_stages=2)
        for _ in range(150):  # phase 1 on the demos
            agent.bc_update(demos.sample(32, 1))
        for _ in range(150):  # phase 2 on demo-only batches
            agent.update(demos.sample(32, 3), num_demo=32)
        batch = demos.sample(256, 1)
        with torch.no_grad():
            z = agent.model.encode({"state": torch.as_tensor(batch["state"][:, 0])})
            mean = agent.model.policy(z, deterministic=True)[0]
        errors[coef] = float((mean - torch.as_tensor(batch["action"][:, 0])).pow(2).mean())
    assert errors[5.0] < 0.5 * errors[0.0], errors


def test_the_learned_term_is_gated_until_the_discriminators_trained() -> None:
    torch.manual_seed(0)
    agent = Demo3Agent(Demo3Config(**TINY, disc_gate=3), {"state": (10,)}, 3, num_stages=2)
    buf = EpisodeBuffer(10**4, seed=0)
    buf.extend(_demo_like_episode(np.random.default_rng(1)) for _ in range(3))
    learned = [agent.update(buf.sample(16, 3))["train/learned_reward"] for _ in range(5)]
    assert learned[:3] == [0.0, 0.0, 0.0] and min(learned[3:]) > 0
    assert agent.state_dict()["disc_updates"] == 5


@pytest.mark.parametrize("disc_balanced", [False, True])
def test_disc_encoder_grad_decides_whether_the_discriminators_train_the_encoder(
    disc_balanced: bool,
) -> None:
    """With every other loss that reaches the encoder switched off, the encoder moves only
    when the discriminators' loss may train it (the paper), not on detached latents (the
    public code)."""
    from demo3_agent.buffer import sample_stage_states

    buf = EpisodeBuffer(10**4, seed=0)
    buf.extend(_demo_like_episode(np.random.default_rng(1)) for _ in range(3))
    quiet = dict(consistency_coef=0.0, reward_coef=0.0, value_coef=0.0, pi_bc_coef=0.0)
    moved = {}
    for grad in (False, True):
        torch.manual_seed(0)
        cfg = Demo3Config(**TINY, **quiet, disc_encoder_grad=grad, disc_balanced=disc_balanced,
                          disc_input="latent")  # fmt: skip
        agent = Demo3Agent(cfg, {"state": (10,)}, 3, num_stages=2)
        before = [p.detach().clone() for p in agent.model.encoders.parameters()]
        rng = np.random.default_rng(0)
        for _ in range(3):
            disc = sample_stage_states([buf], 8, 2, rng) if disc_balanced else None
            agent.update(buf.sample(16, 3), disc_batch=disc)
        after = list(agent.model.encoders.parameters())
        moved[grad] = max(
            float((a.detach() - b).abs().max()) for a, b in zip(after, before, strict=True)
        )
    assert moved[False] == 0.0 and moved[True] > 0.0, moved
    assert Demo3Config(task="ToyPickPlace", schedule="public").disc_encoder_grad is False
    assert Demo3Config(task="ToyPickPlace", schedule="paper").disc_encoder_grad is True
    # measured: detached learns faster
    assert Demo3Config(task="ToyPickPlace").disc_encoder_grad is False


def test_the_default_discriminators_read_the_observations_with_progress_targets() -> None:
    """By default the discriminators have an encoder of their own, untouched by the world
    model's losses, and train towards progress targets; the paper's variant stays."""
    buf = EpisodeBuffer(10**4, seed=0, disc_target="progress", disc_discount=0.9)
    buf.extend(_demo_like_episode(np.random.default_rng(1)) for _ in range(3))
    torch.manual_seed(0)
    cfg = Demo3Config(**TINY)
    assert (cfg.disc_input, cfg.disc_target, cfg.disc_layers) == ("obs", "progress", 2)
    agent = Demo3Agent(cfg, {"state": (10,)}, 3, num_stages=2)
    assert agent.model.disc_encoder is not None
    agent.observe(_demo_like_episode(np.random.default_rng(2))["obs"])
    from demo3_agent.buffer import sample_stage_states

    disc = sample_stage_states([buf], 8, 2, np.random.default_rng(0))
    assert set(np.unique(disc["target"][disc["label"]])) - {0.0}  # soft positives
    assert (disc["target"][~disc["label"]] == 0).all()
    before = [p.detach().clone() for p in agent.model.discriminators.parameters()]
    metrics = agent.update(buf.sample(16, 3), disc_batch=disc)
    assert np.isfinite(metrics["train/disc_loss"])
    after = list(agent.model.discriminators.parameters())
    assert any(float((a.detach() - b).abs().max()) > 0 for a, b in zip(after, before, strict=True))
    paper = Demo3Config(task="ToyPickPlace", schedule="paper")
    assert (paper.disc_input, paper.disc_target, paper.disc_dim, paper.disc_layers,
            paper.disc_activation) == ("latent", "max_stage", 32, 1, "sigmoid")  # fmt: skip


def test_the_warm_start_is_only_used_right_after_a_plan() -> None:
    torch.manual_seed(0)
    agent = Demo3Agent(Demo3Config(**TINY), {"state": (10,)}, action_dim=3, num_stages=2)
    agent.freeze_bc_policy()
    obs = {"state": np.zeros(10, np.float32)}
    agent.act(obs, t0=True)
    assert agent._prev_mean is not None
    agent.act(obs, use_bc=True)  # the BC policy acted: the old plan is no longer one step old
    assert agent._prev_mean is None
    agent.act(obs)
    assert agent._prev_mean is not None
    agent.act(obs, plan=False)
    assert agent._prev_mean is None


def test_seeding_runs_the_burst_before_the_planner_acts(tmp_path, monkeypatch) -> None:
    calls = {"updates": 0, "updates_at_first_plan": None, "bc_acts": 0}
    update, plan = Demo3Agent.update, Demo3Agent._plan

    def counting_update(self, *args, **kwargs):
        calls["updates"] += 1
        return update(self, *args, **kwargs)

    def counting_plan(self, *args, **kwargs):
        if calls["updates_at_first_plan"] is None and not kwargs.get("eval_mode"):
            calls["updates_at_first_plan"] = calls["updates"]
        return plan(self, *args, **kwargs)

    monkeypatch.setattr(Demo3Agent, "update", counting_update)
    monkeypatch.setattr(Demo3Agent, "_plan", counting_plan)
    args = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items()]
    assert main([*args, "--obs=state", "--bc-steps=20", "--bc-eval-every=20",
                 "--eval-episodes=1", "--eval-every=200", "--seed-steps=100", "--alpha0=1",
                 "--steps=200", f"--run-dir={tmp_path}", "--run-name=toy",
                 "--no-progress"]) == 0  # fmt: skip
    # 100 seeding steps by the BC policy, then a 100-update burst before the first plan;
    # one update per step from step 100 on
    assert calls["updates_at_first_plan"] >= 100
    assert calls["updates"] == 100 + 101
    results = json.loads((tmp_path / "toy" / "results.json").read_text())
    point = results["final"]
    assert {"success_rate", "pi_success_rate", "pi_max_stage"} <= set(point)
    header = (tmp_path / "toy" / "eval.csv").read_text().splitlines()[0]
    assert "eval/success_rate" in header and "eval/pi_success_rate" in header


def test_an_untrained_planner_anchored_on_bc_acts_like_bc() -> None:
    """With every value equal (fresh model: zero reward and Q heads), MPPI centred on the BC
    action returns about that action in evaluation, where TD-MPC2's search (centred on 0,
    std 2, an elite drawn at random) returns noise: the 0 % planner beside a 40 % BC policy."""
    torch.manual_seed(0)
    obs = {"state": np.linspace(-1, 1, 10).astype(np.float32)}
    gaps = {}
    for schedule in ("stagegym", "paper"):
        cfg = Demo3Config(**{**TINY, "num_samples": 64, "num_elites": 16}, schedule=schedule)
        agent = Demo3Agent(cfg, {"state": (10,)}, action_dim=3, num_stages=2)
        agent.freeze_bc_policy()
        bc = agent.act(obs, use_bc=True)
        plans = np.stack([agent.act(obs, t0=True, eval_mode=True) for _ in range(20)])
        gaps[schedule] = float(np.abs(plans - bc).mean())
    assert gaps["stagegym"] < 0.15 < gaps["paper"], gaps


def test_bc_noise_and_pessimism_switches_are_off_in_the_paper_presets() -> None:
    for schedule in ("paper", "public"):
        cfg = Demo3Config(task="ToyPickPlace", schedule=schedule)
        assert not (cfg.bc_noise or cfg.mppi_pessimism or cfg.mppi_bc_anchor)
        assert not (cfg.mppi_prior_init or cfg.mppi_eval_mean)
    cfg = Demo3Config(task="ToyPickPlace")
    assert cfg.bc_noise > 0 and cfg.mppi_pessimism and cfg.mppi_bc_anchor


def test_pessimistic_score_takes_the_minimum_over_the_members_asked_for() -> None:
    obs = {"state": np.linspace(-1, 1, 10).astype(np.float32)}
    seen = {}
    for count in (0, 2):
        torch.manual_seed(0)
        cfg = Demo3Config(**{**TINY, "num_q": 4}, mppi_pessimism_members=count)
        agent = Demo3Agent(cfg, {"state": (10,)}, action_dim=3, num_stages=2)
        q_heads, sizes = agent.model.Q, []

        def spy(z, a, members=None, target=False, q_heads=q_heads, sizes=sizes):
            out = q_heads(z, a, members, target=target)
            sizes.append(out.shape[0])
            return out

        agent.model.Q = spy  # type: ignore[method-assign]
        agent.act(obs, t0=True)
        seen[count] = set(sizes)
    # one terminal score per MPPI iteration: all 4 heads, or the 2 drawn
    assert seen == {0: {4}, 2: {2}}, seen
    with pytest.raises(ValueError, match="mppi_pessimism_members"):
        Demo3Config(**{**TINY, "num_q": 2}, mppi_pessimism_members=3)


def test_disc_window_keeps_only_the_states_just_before_a_transition_positive() -> None:
    from demo3_agent.buffer import sample_stage_states

    # stage 0 for 8 steps, then 1 for 8, then success: states t = 0..7 are stage 0
    episode = _demo_like_episode(np.random.default_rng(0))
    paper, windowed = EpisodeBuffer(100, seed=0), EpisodeBuffer(100, seed=0, disc_window=3)
    paper.add(episode)
    windowed.add(episode)
    assert paper._stage_examples()[(0, True)][:, 1].tolist() == list(range(8))
    assert (0, False) not in paper._stage_examples()  # every stage-0 state passes later
    # the last 3 stage-0 states are 3, 2, 1 steps before the grasp; the others are negatives
    assert windowed._stage_examples()[(0, True)][:, 1].tolist() == [5, 6, 7]
    assert windowed._stage_examples()[(0, False)][:, 1].tolist() == [0, 1, 2, 3, 4]
    batch = sample_stage_states([windowed], 4, 2, np.random.default_rng(0))
    assert sorted(set(batch["label"][batch["stage"] == 0].tolist())) == [False, True]
    with pytest.raises(ValueError, match="disc_window"):
        Demo3Config(task="ToyPickPlace", disc_window=-1)
    assert Demo3Config(task="ToyPickPlace").disc_window == 0  # the paper's labels unless asked


def test_every_config_field_has_a_short_docstring() -> None:
    """Each field of ``Demo3Config`` (the ``--help`` of its flag) is defined in 1-3 lines."""
    import ast
    import dataclasses
    import inspect
    import itertools

    import demo3_agent.config as config

    body = next(
        node.body
        for node in ast.parse(inspect.getsource(config)).body
        if isinstance(node, ast.ClassDef) and node.name == "Demo3Config"
    )
    docs = {
        field.target.id: doc.end_lineno - doc.lineno + 1
        for field, doc in itertools.pairwise(body)
        if isinstance(field, ast.AnnAssign) and isinstance(field.target, ast.Name)
        and isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant)
    }  # fmt: skip
    assert set(docs) == {f.name for f in dataclasses.fields(Demo3Config)}
    assert {name: lines for name, lines in docs.items() if lines > 3} == {}


def test_neighbour_targets_lend_passing_targets_to_near_misses() -> None:
    """With a radius, a zero-target state beside a passing one of its stage trains towards
    (nearly) that one's target; by default the targets are the plain ones."""
    assert Demo3Config(task="ToyPickPlace").disc_neighbour_radius == 0.0
    with pytest.raises(ValueError, match="disc_neighbour_radius must be >= 0"):
        Demo3Config(**{**TINY, "disc_neighbour_radius": -0.1})
    obs = {"state": torch.zeros(4, 10)}
    obs["state"][2:] += 5.0  # two passing / failing pairs: one pair close, one far apart
    obs["state"][1, 0] = 0.01
    stage, target = torch.zeros(4, dtype=torch.long), torch.tensor([1.0, 0.0, 1.0, 0.0])
    losses = {}
    for radius in (0.0, 0.4):
        torch.manual_seed(0)
        agent = Demo3Agent(Demo3Config(**{**TINY, "disc_neighbour_radius": radius}),
                           {"state": (10,)}, 3, num_stages=2)  # fmt: skip
        m = agent.model
        features = m._disc_features(stage, None, obs)
        losses[radius] = float(m.disc_loss(stage, target, None, obs))
        lent = m._lent_targets(features, stage, target)
        if radius:
            assert lent[1] > 0.99 and lent[3] > 0.99  # identical states but one coordinate
        else:
            assert torch.equal(lent, target)
    assert losses[0.0] != losses[0.4]


def test_bootstrapped_targets_read_the_slow_discriminators_on_the_next_state() -> None:
    """With ``disc_bootstrap`` a discriminator example's target is 1 where its next state
    passes the stage, else the discount times the slow copy's probability at that state
    (its stored target at an episode's last state); the copy follows the trained
    discriminators at ``tau``. Without progress targets or balanced batches it is refused."""
    from demo3_agent.buffer import sample_stage_states

    assert Demo3Config(task="ToyPickPlace").disc_bootstrap is False
    for wrong in ({"disc_target": "max_stage"}, {"disc_balanced": False}):
        with pytest.raises(ValueError, match="disc_bootstrap needs"):
            Demo3Config(**{**TINY, "disc_bootstrap": True, **wrong})
    episodes = [_demo_like_episode(np.random.default_rng(i)) for i in range(3)]
    episodes[2]["reward"] = np.zeros(20)  # one that never passes: its last state ends it
    buf = EpisodeBuffer(10**4, seed=0, disc_target="progress", disc_discount=0.9)
    buf.extend(episodes)
    plain = sample_stage_states([buf], 64, 2, np.random.default_rng(0))
    disc = sample_stage_states([buf], 64, 2, np.random.default_rng(0), successors=True)
    assert all(np.array_equal(plain[k], disc[k]) for k in plain)  # the same draws, and more
    for state, nxt, nxt_stage, goes_on in zip(
        disc["state"], disc["next_obs"]["state"], disc["next_stage"], disc["continues"], strict=True
    ):
        ((e, t),) = [
            (e, t)
            for e, ep in enumerate(episodes)
            for t in range(20)
            if np.array_equal(ep["obs"]["state"][t + 1], state)
        ]
        assert goes_on == (t + 1 < 20)
        following = t + 1 if goes_on else t
        assert np.array_equal(nxt, episodes[e]["obs"]["state"][following + 1])
        assert nxt_stage == episodes[e]["reward"][following]
    assert not disc["continues"].all() and disc["continues"].any()

    torch.manual_seed(0)
    cfg = Demo3Config(**TINY, disc_bootstrap=True)
    agent = Demo3Agent(cfg, {"state": (10,)}, 3, num_stages=2)
    m = agent.model
    assert Demo3Agent(Demo3Config(**TINY), {"state": (10,)}, 3, 2).model.target_discriminators \
        is None  # fmt: skip
    stage = torch.as_tensor(disc["stage"]).long()
    stored = torch.as_tensor(disc["target"])
    target = agent._bootstrapped(stage, stored, agent._disc_batch(disc))
    next_obs = {"state": torch.as_tensor(disc["next_obs"]["state"])}
    probability = m.disc_target_probability(stage, None, next_obs)
    passes = torch.as_tensor(disc["next_stage"]).long() > stage
    goes_on = torch.as_tensor(disc["continues"])
    assert torch.equal(target[~goes_on], stored[~goes_on])
    assert (target[goes_on & passes] == 1).all()
    rest = goes_on & ~passes
    assert rest.any() and torch.allclose(target[rest], 0.9 * probability[rest])

    slow = [p.clone() for p in m.target_discriminators.parameters()]
    agent.update(buf.sample(16, 3), disc_batch=disc)
    for s, fast, now in zip(slow, m.discriminators.parameters(),
                            m.target_discriminators.parameters(), strict=True):  # fmt: skip
        assert torch.allclose(now, s.lerp(fast.detach(), cfg.tau))
    assert any(not torch.equal(s, now) for s, now in
               zip(slow, m.target_discriminators.parameters(), strict=True))  # fmt: skip
