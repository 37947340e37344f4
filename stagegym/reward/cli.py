"""``stagegym reward plot`` and ``stagegym reward quality``: the learned dense stage reward
along a few rollouts as a PNG, and how well it tracks progress (:mod:`stagegym.reward.quality`).

Like the DEMO3 paper's learned-reward figure: the task's demos plus a few collected episodes
train a :class:`~stagegym.wrappers.DiscriminatorRewardWrapper` (or ``--checkpoint`` loads one),
then the dense reward is drawn along held-out successful expert episodes (green) and failed
rollouts of a noisy expert (red), over the stage bands ``[k - beta, k + beta]``
(:func:`~stagegym.reward.plot.plot_learned_reward`). :func:`expert_policy` and
:func:`auto_demos` give the task's scripted expert and demos to other tools.

Example (Python; the CLI is ``stagegym reward plot ToyPickPlace --out reward.png``):
    >>> from stagegym.reward.cli import learned_reward_rollouts
    >>> runs = learned_reward_rollouts("ToyPickPlace", successes=1, failures=1,
    ...                                train_episodes=4, updates=20, progress=False)
    >>> sorted(runs["rollouts"][0])
    ['dense', 'learned', 'seed', 'stage', 'success']
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from stagegym.core import with_task_cameras
from stagegym.episodes import run_episode
from stagegym.extras import require
from stagegym.reward.plot import plot_learned_reward
from stagegym.specs import get_spec

__all__ = [
    "Policy",
    "add_parser",
    "auto_demos",
    "expert_policy",
    "fit_wrapper",
    "learned_reward_rollouts",
    "learner_scorer",
    "parse_setting",
    "planner_quality",
    "plot_env_kwargs",
    "plot_learned_reward",
    "quality_table",
]

Policy = Callable[[Any, dict[str, np.ndarray]], np.ndarray]
"""An action for ``(env.unwrapped, observation)``."""


def expert_policy(task: str) -> tuple[Any, Policy]:
    """The scripted expert of ``task`` (a task id) and a :data:`Policy` acting with it.

    Call ``expert.reset(env.unwrapped)`` at the start of each episode.
    """
    from stagegym.experts import get_expert

    expert = get_expert(task)

    def act(env: Any, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.asarray(expert.act(env, obs), np.float32)

    return expert, act


def _noisy(policy: Policy, p: float, rng: np.random.Generator, space: gym.Space) -> Policy:
    def act(env: Any, obs: dict[str, np.ndarray]) -> np.ndarray:
        if rng.random() < p:
            return rng.uniform(space.low, space.high).astype(np.float32)
        return policy(env, obs)

    return act


class _Driven:
    """An :class:`~stagegym.episodes.EnvPolicy`: ``expert`` is reset at each episode's start
    (its phase state), ``policy`` (the expert's action, maybe made noisy) acts."""

    def __init__(self, expert: Any, policy: Policy) -> None:
        self.expert, self.policy = expert, policy

    def reset(self, env: Any) -> None:
        self.expert.reset(env)

    def act(self, env: Any, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self.policy(env, obs)


def _episode(env: gym.Env, expert: Any, policy: Policy, seed: int) -> dict[str, Any]:
    learned: list[float] = []
    result = run_episode(
        env,
        _Driven(expert, policy),
        seed=seed,
        observations=True,
        on_step=lambda obs, reward, info: learned.append(float(info.get("learned_reward", 0.0))),
    )
    rows, stages = result.observations, np.asarray(result.stages[1:])
    return {
        "observations": {k: np.stack([r[k] for r in rows]) for k in rows[0]},
        "rewards": stages.astype(np.float32),
        "stage": stages,
        "dense": np.asarray(result.rewards),
        "learned": np.asarray(learned),
        "success": result.success,
        "seed": seed,
    }


def fit_wrapper(
    task: str,
    *,
    train_episodes: int = 12,
    updates: int = 300,
    demos: Any = "auto",
    checkpoint: str | Path | None = None,
    obs_mode: str = "state",
    image_size: int | None = None,
    seed: int = 0,
    device: str = "auto",
    bar: Any = None,
    config: Mapping[str, Any] | None = None,
) -> tuple[Any, Any, Policy, np.random.Generator]:
    """A :class:`~stagegym.wrappers.DiscriminatorRewardWrapper` on ``task`` whose learner is
    fitted offline: the demos (``"auto"``: :func:`auto_demos`) plus ``train_episodes``
    episodes of the noisy expert (random-action rates 0.3 / 0.6 / 0.9 / 1.0, seeds 10,000
    on), then ``updates`` extra gradient steps; or loaded from ``checkpoint``. Returns the
    wrapper, the expert, its :data:`Policy` and the generator of the random actions; each
    episode is counted on ``bar`` if one is given. ``config``: fields of
    :class:`~stagegym.reward.RewardConfig` for the learner."""
    from stagegym.wrappers import DiscriminatorRewardWrapper

    spec = get_spec(task)
    expert, act = expert_policy(spec.id)
    rng = np.random.default_rng(seed)
    env = gym.make(spec.id, **plot_env_kwargs(expert.env_kwargs, obs_mode, image_size))
    if checkpoint is None and demos == "auto":
        demos = auto_demos(spec.id, env, expert, act, seed, bar)
    wrapped = DiscriminatorRewardWrapper(
        env, demos=None if checkpoint is not None else demos, seed=seed, device=device,
        **dict(config or {}),
    )  # fmt: skip
    if checkpoint is not None:
        wrapped.load(checkpoint)
        return wrapped, expert, act, rng
    for i in range(train_episodes):
        p = (0.3, 0.6, 0.9, 1.0)[i % 4]
        _episode(wrapped, expert, _noisy(act, p, rng, env.action_space), 10_000 + i)
        if bar is not None:
            bar.update()
    wrapped.learner.update(updates)
    return wrapped, expert, act, rng


def learned_reward_rollouts(
    task: str,
    *,
    successes: int = 3,
    failures: int = 3,
    noise: float = 0.7,
    train_episodes: int = 12,
    updates: int = 300,
    demos: Any = "auto",
    checkpoint: str | Path | None = None,
    obs_mode: str = "state",
    image_size: int | None = None,
    seed: int = 0,
    device: str = "auto",
    progress: bool = True,
    quality_episodes: int = 10,
) -> dict[str, Any]:
    """Train (or load) the learned reward on ``task`` and roll out successes and failures.

    ``demos="auto"`` uses the task's shipped demos where there are any and 10 fresh expert
    episodes otherwise; ``obs_mode="state"`` (privileged state, no cameras: fast) or
    ``"rgb"`` (the task's cameras, the visual setting). Failures are rollouts of the expert
    with ``noise`` probability of a random action that miss success. Returns a dict with
    ``rollouts`` (per episode: ``seed``, ``success``, ``stage``, ``dense``, ``learned``),
    ``num_stages``, ``beta``, ``task``, the learner's ``stats`` and, with
    ``quality_episodes`` held-out episodes per noise rate (state observations only), its
    ``quality`` (:func:`stagegym.reward.quality.reward_quality`).
    """
    from tqdm.auto import tqdm

    spec = get_spec(task)
    bar = tqdm(desc=f"reward plot {spec.name}", disable=not progress, unit="episode")
    wrapped, expert, act, rng = fit_wrapper(
        spec.id, train_episodes=train_episodes, updates=updates, demos=demos,
        checkpoint=checkpoint, obs_mode=obs_mode, image_size=image_size, seed=seed,
        device=device, bar=bar,
    )  # fmt: skip
    env = wrapped.env

    rollouts: list[dict[str, Any]] = []
    seed_ = 20_000
    while sum(r["success"] for r in rollouts) < successes and seed_ < 20_000 + 5 * successes:
        run = _episode(wrapped, expert, act, seed_)
        seed_ += 1
        bar.update()
        if run["success"]:
            rollouts.append(run)
    found, tries = 0, 0
    while found < failures and tries < 20 * max(failures, 1):
        run = _episode(wrapped, expert, _noisy(act, noise, rng, env.action_space), 30_000 + tries)
        tries += 1
        bar.update()
        if not run["success"]:
            rollouts.append(run)
            found += 1
    bar.close()
    for run in rollouts:
        run.pop("observations")
        run.pop("rewards")
    quality = None
    if quality_episodes and obs_mode == "state":
        from stagegym.reward import quality as q

        held = q.heldout_rollouts(spec.id, episodes=quality_episodes, progress=False)
        scores = q.score_episodes(learner_scorer(wrapped.learner), held)
        quality = q.reward_quality(scores, held, spec.num_stages)
    env.close()
    return {
        "task": spec.id,
        "num_stages": spec.num_stages,
        "beta": wrapped.learner.beta,
        "rollouts": rollouts,
        "stats": dict(wrapped.learner.last_stats),
        "obs_mode": obs_mode,
        "quality": quality,
    }


def plot_env_kwargs(
    expert_kwargs: Mapping[str, Any], obs_mode: str, image_size: int | None = None
) -> dict[str, Any]:
    """The ``gym.make`` kwargs of :func:`learned_reward_rollouts`: the expert's own, in the
    plot's ``obs_mode`` (``"state"``: no cameras; ``"rgb"``: the task's cameras, with the
    ``state`` key kept for an expert made for a state mode).

    Example:
        >>> plot_env_kwargs({"obs_mode": "state", "cameras": ()}, "rgb", 64)
        {'obs_mode': 'rgb+state', 'image_size': 64}
    """
    if obs_mode == "state":
        kwargs = {**expert_kwargs, "obs_mode": "state", "cameras": ()}
    elif obs_mode == "rgb":
        kwargs = with_task_cameras({"obs_mode": "rgb", **expert_kwargs})
    else:
        raise ValueError(f"obs_mode must be 'state' or 'rgb', got {obs_mode!r}")
    if image_size is not None:
        kwargs["image_size"] = image_size
    return kwargs


def auto_demos(
    task: str, env: gym.Env, expert: Any, act: Policy, seed: int = 0, bar: Any = None
) -> Any:
    """The shipped demos of ``task`` rendered like ``env``, else 10 fresh episodes of the
    expert (``act``, from :func:`expert_policy`) on seeds ``seed, seed + 1, ...``, each
    counted on the progress ``bar`` (anything with ``update()``) if one is given."""
    from stagegym.demos import DemoNotFoundError, load

    u = env.unwrapped
    try:
        return load(task, image_size=u.image_size, cameras=u.cameras, obs_mode=u.obs_mode)
    except (DemoNotFoundError, LookupError):
        pass
    episodes = []
    for i in range(10):
        episodes.append(_episode(env, expert, act, seed + i))
        if bar is not None:
            bar.update()
    return episodes


def _cmd_plot(args: argparse.Namespace) -> int:
    require("torch", "reward", "stagegym reward plot")  # before any rollout is made
    runs = learned_reward_rollouts(
        args.task,
        successes=args.successes,
        failures=args.failures,
        noise=args.noise,
        train_episodes=args.train_episodes,
        updates=args.updates,
        checkpoint=args.checkpoint,
        obs_mode=args.obs_mode,
        image_size=args.image_size,
        seed=args.seed,
        device=args.device,
        progress=not args.quiet,
    )
    out = plot_learned_reward(runs, args.out or f"{get_spec(args.task).name}-learned-reward.png")
    ok = [r for r in runs["rollouts"] if r["success"]]
    bad = [r for r in runs["rollouts"] if not r["success"]]
    for name, group in (("success", ok), ("failure", bad)):
        if group:
            mean = np.mean([r["learned"][r["stage"] < runs["num_stages"]].mean() for r in group])
            print(f"{name}: {len(group)} rollouts, mean learned term below success {mean:+.3f}")
    if runs["quality"] is not None:
        from stagegym.reward.quality import format_quality

        quality = runs["quality"]
        print(f"on {quality['episodes']} held-out rollouts: Spearman {quality['pooled_rho']:+.2f} "
              f"with the dense reward, AUC {quality['auc']:.2f} (mean over stages)")  # fmt: skip
        print(format_quality({"learned": quality}))
    print(f"wrote {out}")
    return 0


def learner_scorer(learner: Any) -> Any:
    """A :data:`stagegym.reward.quality.Scorer` of a
    :class:`~stagegym.reward.StageRewardLearner`: ``tanh`` of its logits, trained or not."""

    def score(obs: Mapping[str, np.ndarray], stage: np.ndarray) -> np.ndarray:
        return np.tanh(learner.logits({k: obs[k] for k in learner.keys}, stage))

    return score


def quality_table(
    task: str,
    *,
    run: str | Path | None = None,
    learner: str | Path | None = None,
    untrained: bool = False,
    episodes: int = 15,
    train_episodes: int = 24,
    updates: int = 2000,
    seed: int = 0,
    device: str = "cpu",
    progress: bool = True,
    heldout: list[Any] | None = None,
    config: Mapping[str, Any] | None = None,
    planner_episodes: int = 0,
) -> dict[str, Any]:
    """:func:`stagegym.reward.quality.reward_quality` of one learned reward on ``task``'s
    held-out rollouts, beside the floor (fresh, untrained discriminators), the task's own
    progress measure where it has one (``progress``: a reward that knew the distances its
    stages threshold, the most a learned term can reach against a dense reward that also
    scores other things) and the ceiling (the simulator's dense reward):
    ``{"task", "num_stages", "rows": {name: quality}}``.

    The learned reward is a DEMO3 run's discriminators (``run``), a learner saved with
    ``wrapper.save()`` (``learner``), or (neither given) a wrapper learner fitted here by
    :func:`fit_wrapper` from the task's demos plus ``train_episodes`` noisy-expert episodes
    and ``updates`` gradient steps; ``untrained``: the floor alone beside the ceiling.
    ``heldout``: rollouts from :func:`stagegym.reward.quality.heldout_rollouts` to reuse (in
    state observations; a run on pixels makes its own). ``config``: fields of
    :class:`~stagegym.reward.RewardConfig` for the fitted learner. ``planner_episodes``
    (with ``run``): also ``"planner"``, :func:`planner_quality` on that many episodes.
    """
    from stagegym.reward import quality as q

    spec = get_spec(task)
    rows: dict[str, Any] = {}
    if run is not None:
        torch = require("torch", "agent", "stagegym reward quality --run")
        from demo3_agent.evaluate import load_run

        torch.set_num_threads(1)
        cfg, agent, state, _ = load_run(run, device=device)
        kwargs = (
            plot_env_kwargs(expert_policy(spec.id)[0].env_kwargs, cfg.obs, cfg.image_size)
            if cfg.obs == "rgb"
            else None
        )
        if kwargs is not None or heldout is None:
            heldout = q.heldout_rollouts(spec.id, episodes=episodes, env_kwargs=kwargs,
                                         progress=progress)  # fmt: skip
        held = heldout
        rows[f"run@{state['step']}"] = q.reward_quality(
            q.score_episodes(agent.learned_term, held), held, spec.num_stages
        )
    else:
        held = heldout or q.heldout_rollouts(spec.id, episodes=episodes, progress=progress)
    if not untrained and run is None:
        wrapped = fit_wrapper(spec.id, train_episodes=train_episodes, updates=updates,
                              checkpoint=learner, seed=seed, device=device,
                              config=config)[0]  # fmt: skip
        name = "learner" if learner is not None else "fitted"
        rows[name] = q.reward_quality(
            q.score_episodes(learner_scorer(wrapped.learner), held), held, spec.num_stages
        )
        wrapped.close()
    floor_env = gym.make(spec.id, **plot_env_kwargs(expert_policy(spec.id)[0].env_kwargs, "state"))
    from stagegym.reward.learner import StageRewardLearner

    fresh = StageRewardLearner(floor_env.observation_space, spec.num_stages, seed=seed,
                               device=device)  # fmt: skip
    floor_env.close()
    if fresh.keys and all(k in held[0].obs for k in fresh.keys):
        rows["untrained"] = q.reward_quality(
            q.score_episodes(learner_scorer(fresh), held), held, spec.num_stages
        )
    rows.update(_ceilings(held, spec.num_stages))
    table = {"task": spec.id, "num_stages": spec.num_stages, "rows": rows}
    if run is not None and planner_episodes:
        table["planner"] = planner_quality(cfg, agent, planner_episodes, f"run@{state['step']}")
    return table


def planner_quality(cfg: Any, agent: Any, episodes: int, name: str = "run") -> dict[str, Any]:
    """A DEMO3 run's term (row ``name``), the task's progress and the dense reward scored
    on ``episodes`` fresh episodes of the run's planner (``cfg`` and ``agent`` from
    :func:`demo3_agent.evaluate.load_run`) in its own env with ``reward_mode="dense"``, the
    planner's draws seeded by 0: ``{"episodes", "successes", "highest_stage", "rows"}``
    (``highest_stage``: the mean over episodes)."""
    import torch

    from demo3_agent.evaluate import PlannerPolicy
    from stagegym import training
    from stagegym.reward import quality as q

    env = training.make_env(cfg, reward_mode="dense")
    try:
        torch.manual_seed(0)
        with torch.no_grad():
            planned = q.policy_rollouts(env, PlannerPolicy(agent), episodes=episodes)
    finally:
        env.close()
    n = agent.num_stages
    rows = {name: q.reward_quality(q.score_episodes(agent.learned_term, planned), planned, n)}
    rows.update(_ceilings(planned, n))
    return {
        "episodes": episodes,
        "successes": sum(e.success for e in planned),
        "highest_stage": float(np.mean([e.stage.max() for e in planned])),
        "rows": rows,
    }


def _ceilings(episodes: list[Any], num_stages: int) -> dict[str, dict[str, Any]]:
    """The rows a learned term is read against on ``episodes``: the task's own progress
    (``progress``, where it has one) and its dense reward (``dense``)."""
    from stagegym.reward import quality as q

    rows = {}
    if all(e.progress is not None for e in episodes):
        rows["progress"] = q.reward_quality([e.progress for e in episodes], episodes, num_stages)
    rows["dense"] = q.reward_quality([e.dense for e in episodes], episodes, num_stages)
    return rows


def parse_setting(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` with VALUE read as JSON where it parses (numbers, true/false), else as
    a string.

    Example:
        >>> [parse_setting(t) for t in ("target=max_stage", "hidden_dim=32", "balanced=false")]
        [('target', 'max_stage'), ('hidden_dim', 32), ('balanced', False)]
    """
    import json

    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def _cmd_quality(args: argparse.Namespace) -> int:
    import json

    require("torch", "reward", "stagegym reward quality")  # before any rollout is made
    from stagegym.reward.quality import format_quality

    if sum(bool(x) for x in (args.run, args.learner, args.untrained)) > 1:
        raise SystemExit(
            "stagegym reward quality: give at most one of --run, --learner, --untrained"
        )
    if args.planner_episodes and not args.run:
        raise SystemExit("stagegym reward quality: --planner-episodes needs --run")
    table = quality_table(
        args.task, run=args.run, learner=args.learner, untrained=args.untrained,
        episodes=args.episodes, train_episodes=args.train_episodes, updates=args.updates,
        seed=args.seed, device=args.device, progress=not args.quiet,
        config=dict(parse_setting(text) for text in args.set),
        planner_episodes=args.planner_episodes,
    )  # fmt: skip
    rows = table["rows"]
    first = next(iter(rows.values()))
    print(f"{table['task']}: {first['episodes']} held-out episodes ({first['successes']} "
          f"successes), per stage below success")  # fmt: skip
    print(format_quality(rows))
    if "planner" in table:
        planned = table["planner"]
        print(f"\nthe run's own planner: {planned['episodes']} episodes ({planned['successes']} "
              f"successes), per stage below success")  # fmt: skip
        print(format_quality(planned["rows"]))
    if args.json:
        Path(args.json).write_text(json.dumps(table, indent=1, default=float))
        print(f"wrote {args.json}")
    return 0


def add_parser(subparsers: Any) -> None:
    """Attach ``stagegym reward plot`` to the main CLI."""
    parser = subparsers.add_parser("reward", help="learned dense stage reward tools")
    sub = parser.add_subparsers(dest="reward_command", required=True)
    p = sub.add_parser("plot", help="PNG of the learned reward along success/failure rollouts")
    p.add_argument("task", help="task id or name with a scripted expert, e.g. ToyPickPlace")
    p.add_argument("--out", help="PNG path (default: <Task>-learned-reward.png)")
    p.add_argument("--checkpoint", help="load a learner saved with wrapper.save() instead")
    p.add_argument("--obs-mode", choices=("state", "rgb"), default="state")
    p.add_argument("--image-size", type=int, default=None)
    p.add_argument("--successes", type=int, default=3)
    p.add_argument("--failures", type=int, default=3)
    p.add_argument("--noise", type=float, default=0.7, help="random-action rate of failures")
    p.add_argument("--train-episodes", type=int, default=12)
    p.add_argument("--updates", type=int, default=300, help="extra gradient steps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="auto")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_plot)
    q = sub.add_parser(
        "quality",
        help="how well a learned reward tracks progress on held-out rollouts (per stage)",
    )
    q.add_argument("task", help="task id or name with a scripted expert, e.g. ToyPickPlace")
    q.add_argument("--run", help="score a DEMO3 run folder's discriminators")
    q.add_argument("--learner", help="score a learner saved with wrapper.save()")
    q.add_argument("--untrained", action="store_true", help="only the floor and the ceiling")
    q.add_argument("--episodes", type=int, default=15, help="held-out episodes per noise rate")
    q.add_argument("--planner-episodes", type=int, default=0,
                   help="with --run: score its term on its own planner's episodes too")  # fmt: skip
    q.add_argument("--train-episodes", type=int, default=24,
                   help="noisy-expert episodes the fitted learner trains on")  # fmt: skip
    q.add_argument("--updates", type=int, default=2000, help="the fitted learner's steps")
    q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a RewardConfig field of the fitted learner: target=max_stage")  # fmt: skip
    q.add_argument("--json", help="also write the figures to this JSON file")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--device", default="cpu")
    q.add_argument("--quiet", action="store_true")
    q.set_defaults(func=_cmd_quality)
