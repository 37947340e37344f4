"""``stagegym reward plot``: the learned dense stage reward along a few rollouts, as a PNG.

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
from stagegym.reward.plot import plot_learned_reward
from stagegym.specs import get_spec

__all__ = [
    "Policy",
    "add_parser",
    "auto_demos",
    "expert_policy",
    "learned_reward_rollouts",
    "plot_env_kwargs",
    "plot_learned_reward",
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
) -> dict[str, Any]:
    """Train (or load) the learned reward on ``task`` and roll out successes and failures.

    ``demos="auto"`` uses the task's shipped demos where there are any and 10 fresh expert
    episodes otherwise; ``obs_mode="state"`` (privileged state, no cameras: fast) or
    ``"rgb"`` (the task's cameras, the visual setting). Failures are rollouts of the expert
    with ``noise`` probability of a random action that miss success. Returns a dict with
    ``rollouts`` (per episode: ``seed``, ``success``, ``stage``, ``dense``, ``learned``),
    ``num_stages``, ``beta``, ``task`` and the learner's ``stats``.
    """
    from tqdm.auto import tqdm

    from stagegym.wrappers import DiscriminatorRewardWrapper

    spec = get_spec(task)
    expert, act = expert_policy(spec.id)
    rng = np.random.default_rng(seed)
    env = gym.make(spec.id, **plot_env_kwargs(expert.env_kwargs, obs_mode, image_size))
    bar = tqdm(desc=f"reward plot {spec.name}", disable=not progress, unit="episode")

    if checkpoint is None and demos == "auto":
        demos = auto_demos(spec.id, env, expert, act, seed, bar)
    wrapped = DiscriminatorRewardWrapper(
        env, demos=None if checkpoint is not None else demos, seed=seed, device=device
    )
    if checkpoint is not None:
        wrapped.load(checkpoint)
    else:
        for i in range(train_episodes):
            p = (0.3, 0.6, 0.9, 1.0)[i % 4]
            _episode(wrapped, expert, _noisy(act, p, rng, env.action_space), 10_000 + i)
            bar.update()
        wrapped.learner.update(updates)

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
    env.close()
    return {
        "task": spec.id,
        "num_stages": spec.num_stages,
        "beta": wrapped.learner.beta,
        "rollouts": rollouts,
        "stats": dict(wrapped.learner.last_stats),
        "obs_mode": obs_mode,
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
    print(f"wrote {out}")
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
