"""What every trainer on the suite shares: DEMO3's (``python -m demo3_agent.train``) and the
SB3 baselines' (``python -m stagegym.baselines.train``).

- :func:`make_env`, :func:`load_demos`: the task and its demos as a config asks for them
  (``obs="state"`` drops the cameras; the demos rendered at the agent's cameras and size).
- :func:`eval_seed`: the seed of a run's evaluation episodes.
- :class:`RunClock`: wall-clock hours per 100k environment steps.
- :func:`refuse_earlier_run`, :func:`check_same_run`, :func:`checkpoint_path`: a run folder
  is continued only with ``--resume``, and only by the run it holds (a ``--resume`` that finds
  no checkpoint starts a new run and says so, :func:`nothing_to_resume`); a checkpoint is written
  beside its target and committed with :func:`stagegym.checkpoints.commit` (the one it
  replaces kept as the fallback).
- :func:`run_results`: the ``results.json`` fields every trainer writes
  (:mod:`stagegym.evaluation`).
- :func:`training_main`: the body of a trainer's ``main()`` (flags, errors, the
  :func:`run_summary` line; Ctrl-C is one line saying how to resume, exit status 130),
  :func:`resume_command` and :func:`invoked_as`: the command line that resumes a run.

A config is any object with the fields of :class:`TrainingConfig` (both trainers' dataclasses
have them).

Example:
    >>> from stagegym.baselines.config import BaselineConfig
    >>> cfg = BaselineConfig(task="ToyPickPlace", obs="state", seed=2)
    >>> env = make_env(cfg)
    >>> sorted(env.observation_space.spaces), eval_seed(cfg)
    (['proprio', 'state'], 1002000)
"""

from __future__ import annotations

import argparse
import contextlib
import contextvars
import dataclasses
import shlex
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

import stagegym
from stagegym.atomic import discard, stale_temp_files, temp_path
from stagegym.checkpoints import commit, read_json
from stagegym.dataclass_cli import parse_config, training_errors
from stagegym.errors import DifferentRunError, RunWarning

__all__ = [
    "RunClock",
    "TrainingConfig",
    "check_same_run",
    "checkpoint_path",
    "eval_seed",
    "invoked_as",
    "load_demos",
    "make_env",
    "nothing_to_resume",
    "refuse_earlier_run",
    "relabel_stages",
    "resume_command",
    "run_results",
    "run_summary",
    "training_main",
]


class TrainingConfig(Protocol):
    """The config fields this module reads."""

    task: str
    seed: int
    steps: int
    obs: str
    image_size: int | None
    demos: str | None
    num_demos: int | None

    def to_dict(self) -> dict[str, Any]: ...


def make_env(cfg: TrainingConfig, **overrides: Any) -> gym.Env:
    """The task as the learner sees it: ``obs="state"`` makes it without cameras, otherwise
    ``image_size`` (if set) overrides the task's; ``overrides`` go to ``gym.make``."""
    kwargs: dict[str, Any] = {}
    if cfg.obs == "state":
        kwargs.update(obs_mode="state", cameras=())
    elif cfg.image_size is not None:
        kwargs["image_size"] = cfg.image_size
    if getattr(cfg, "stages", None) is not None:
        kwargs["stages"] = cfg.stages  # a task's stage granularity (ToyStack's stages=)
    kwargs.update(overrides)
    return gym.make(stagegym.get_spec(cfg.task).id, **kwargs)


def load_demos(
    cfg: TrainingConfig,
    *,
    image_size: int | None = None,
    cameras: Sequence[str] | None = None,
    progress: bool = False,
) -> list[Any]:
    """The first ``cfg.num_demos`` episodes (``None``: the paper's count, else all) of
    ``cfg.demos`` (``None``: the task's shipped demos) as :class:`stagegym.demos.Episode`
    objects, rendered at ``image_size`` and ``cameras`` (``None``: the task's), or state
    vectors only with ``obs="state"``. A file with no episodes is a
    :class:`~stagegym.errors.DemoFormatError` (a ``ValueError``) naming it (the given file,
    not the render cache's copy)."""
    from stagegym.demos import load
    from stagegym.errors import DemoFormatError

    spec = stagegym.get_spec(cfg.task)
    source = cfg.demos or spec.id
    if cfg.obs == "state":
        ds = load(source, obs_mode="state", cameras=[], progress=progress)
    else:
        cameras = None if cameras is None else list(cameras)
        ds = load(source, image_size=image_size, cameras=cameras, progress=progress)
    if not len(ds):
        # the user's file, not the render cache's copy of it (ds.path)
        where = cfg.demos if cfg.demos else f"the shipped demos of {spec.id}"
        raise DemoFormatError(
            f"{where}: holds no episodes, no demonstrations to train on (pass --demos with a "
            "file that has some)"
        )
    count = cfg.num_demos if cfg.num_demos is not None else (spec.paper_demos or len(ds))
    episodes = [ds[i] for i in range(min(count, len(ds)))]
    if getattr(cfg, "stages", None) is not None:
        episodes = relabel_stages(episodes, make_env(cfg))
    return episodes


def relabel_stages(episodes: Sequence[Any], env: gym.Env) -> list[Any]:
    """``episodes`` (:class:`stagegym.demos.Episode`, with simulator states) with the stage
    rewards that ``env`` pays along them: each is replayed there, so demos recorded at one
    stage granularity serve a task made at another (e.g. ``stages=2``). Refuses an episode
    whose replay does not reach the success it recorded."""
    from stagegym.demos.replay import replay_episode

    out = []
    for episode in episodes:
        if episode.states is None:
            raise ValueError(
                f"demo episode {episode.index}: relabelling stages needs simulator states"
            )
        result = replay_episode(env, episode, mode="states")
        rewards = np.asarray(result.rewards, np.float32)
        num_stages = env.unwrapped.num_stages
        if bool(episode.success) != bool(rewards.max(initial=0) >= num_stages):
            raise ValueError(
                f"demo episode {episode.index}: replayed at {num_stages} stages it "
                f"{'no longer' if episode.success else 'now'} reaches success"
            )
        out.append(dataclasses.replace(episode, rewards=rewards,
                                       max_stage=int(rewards.max(initial=0))))  # fmt: skip
    env.close()
    return out


def eval_seed(cfg: TrainingConfig) -> int:
    """The seed of a run's first evaluation episode (episode ``i`` gets ``+ i``, see
    :func:`stagegym.evaluation.evaluate_policy`): ``10**6 + 1000 * seed``.

    Every evaluation of a run, and of every method with the same seed, faces the same
    episodes, so curves differ by the policy alone; the offset keeps them apart from the
    training episodes' seeds (counted up from small numbers) and 1000 apart per run seed."""
    return 10**6 + cfg.seed * 1000


class RunClock:
    """The wall-clock speed of a run, evaluations and checkpoints included: this process's
    part (a resumed run counts from the step it resumed at) plus, when given, what earlier
    processes of the run measured (``seconds_before`` over ``steps_before`` steps), so a
    resumed run's figure is the whole run's, not its last segment's.

    Example:
        >>> clock = RunClock(first_step=500)
        >>> 0 <= clock.hours_per_100k(1500) < 1
        True
        >>> RunClock(300, seconds_before=36.0, steps_before=300).hours_per_100k(300)
        3.3333333333333335
    """

    def __init__(
        self, first_step: int = 0, *, seconds_before: float = 0.0, steps_before: int = 0
    ) -> None:
        self.first_step = int(first_step)
        self.seconds_before = float(seconds_before)
        self.steps_before = int(steps_before)
        self.started = time.perf_counter()

    def totals(self, step: int) -> tuple[float, int]:
        """Seconds and steps timed over the whole run at ``step`` (this process's seconds
        count only once it has run a step: a resume with nothing left to do adds none)."""
        steps_run = max(int(step) - self.first_step, 0)
        seconds = time.perf_counter() - self.started if steps_run else 0.0
        return self.seconds_before + seconds, self.steps_before + steps_run

    def hours_per_100k(self, step: int) -> float:
        """Hours per 100k environment steps at the rate of the steps timed so far."""
        seconds, steps = self.totals(step)
        if not steps:  # nothing timed yet: this process's rate so far
            seconds = time.perf_counter() - self.started
        return seconds / 3600 / max(steps, 1) * 100_000


def refuse_earlier_run(run_dir: Path, traces: Iterable[Path], resume: bool) -> None:
    """Without ``resume``, a ``FileExistsError`` if any of ``traces`` (a checkpoint, saved
    episodes, ``results.json``: what an earlier run leaves) exists."""
    if not resume and any(Path(p).exists() for p in traces):
        raise FileExistsError(
            f"{run_dir} holds an earlier run: pass --resume to continue it, or another --run-name"
        )


def nothing_to_resume(run_dir: Path) -> None:
    """Say that a ``--resume`` found no checkpoint in ``run_dir`` (no run there yet, or one
    stopped before its first checkpoint) and that a new run starts there: a
    :class:`~stagegym.errors.RunWarning`, which the trainers print as one line.

    A new run rather than a refusal: the harness passes ``--resume`` to every run whose
    folder exists, and the command a stopped run prints to resume it has it too, so a run
    stopped before its first checkpoint goes on being started the same way."""
    warnings.warn(
        f"--resume: no run in {run_dir} to resume (no checkpoint); starting a new one",
        RunWarning,
        stacklevel=2,
    )


def check_same_run(cfg: TrainingConfig, run_dir: Path, identity: Sequence[str]) -> None:
    """On ``--resume``: a :class:`~stagegym.errors.DifferentRunError` naming each ``identity``
    field in which ``cfg`` differs from the run's ``config.json`` (a field newer than that
    file counts as its default). No ``config.json`` (the run never started) passes."""
    path = run_dir / "config.json"
    if not path.exists():
        return
    earlier = read_json(path)
    defaults = {f.name: f.default for f in dataclasses.fields(cfg)}  # type: ignore[arg-type]
    now = cfg.to_dict()
    diff = {
        k: (earlier.get(k, defaults[k]), v)
        for k, v in now.items()
        if k in identity and earlier.get(k, defaults[k]) != v
    }
    if diff:
        raise DifferentRunError(
            f"--resume: {run_dir} holds a different run: "
            + ", ".join(f"{k} was {a!r}, now {b!r}" for k, (a, b) in diff.items())
        )


@contextlib.contextmanager
def checkpoint_path(path: Path, *, directory: bool = False) -> Iterator[Path]:
    """A fresh temporary file (or folder) beside ``path`` to write a checkpoint to
    (:func:`stagegym.atomic.temp_path`); on a clean exit it becomes ``path`` through
    :func:`stagegym.checkpoints.commit`, which keeps the checkpoint it replaces as the
    fallback; on an exception it is deleted. Temporaries of killed writers go first.

    Example:
        >>> import tempfile, pathlib
        >>> run = pathlib.Path(tempfile.mkdtemp())
        >>> for step in (1, 2):
        ...     with checkpoint_path(run / "checkpoint", directory=True) as tmp:
        ...         _ = (tmp / "state.txt").write_text(str(step))
        >>> sorted(p.name for p in run.iterdir())
        ['checkpoint', 'checkpoint.prev']
    """
    path = Path(path)
    for stale in stale_temp_files(path):
        discard(stale)
    tmp = temp_path(path, directory=directory)
    try:
        yield tmp
    except BaseException:
        discard(tmp)
        raise
    commit(tmp, path)


def run_results(
    cfg: TrainingConfig,
    method: str,
    state: Mapping[str, Any],
    hours_per_100k: float | None,
    device: str,
) -> dict[str, Any]:
    """The fields of ``results.json`` every trainer writes (:mod:`stagegym.evaluation`),
    from the run's ``state``: its ``step`` and evaluation ``curve``."""
    curve = state["curve"]
    return {
        "task": stagegym.get_spec(cfg.task).id,
        "method": method,
        "seed": cfg.seed,
        "steps": state["step"],
        "budget": cfg.steps,
        "complete": state["step"] >= cfg.steps,
        "final": curve[-1] if curve else None,
        "curve": curve,
        "hours_per_100k": hours_per_100k,
        "device": device,
    }


def run_summary(results: Mapping[str, Any], detail: str = "") -> str:
    """The line a trainer prints at the end: task, method, seed, steps, the final success
    rate and max stage (then ``detail``), and the speed on the device.

    Example:
        >>> run_summary({"task": "StageGym/ToyPickPlace-v0", "method": "sac", "seed": 1,
        ...              "steps": 400, "final": {"success_rate": 0.5, "max_stage": 1.5},
        ...              "hours_per_100k": 0.7, "device": "cpu (1 thread)"})
        'StageGym/ToyPickPlace-v0 sac seed 1: 400 steps, final success rate 0.50, max stage 1.50; 0.7 h per 100k steps on cpu (1 thread)'
    """  # noqa: E501
    final = results["final"] or {}
    hours = results.get("hours_per_100k")
    nan = float("nan")
    return (
        f"{results['task']} {results['method']} seed {results['seed']}: {results['steps']} "
        f"steps, final success rate {final.get('success_rate', nan):.2f}, max stage "
        f"{final.get('max_stage', nan):.2f}{detail}; "
        f"{nan if hours is None else hours:.1f} h per 100k steps on {results['device']}"
    )


#: the command line a trainer was started with, when a wrapper started it (``stagegym
#: train METHOD ...``): what :func:`resume_command` repeats
_INVOKED_AS: contextvars.ContextVar[tuple[str, ...] | None] = contextvars.ContextVar(
    "invoked_as", default=None
)


@contextlib.contextmanager
def invoked_as(command: Sequence[str]) -> Iterator[None]:
    """Within the block, the trainers' :func:`resume_command` repeats ``command`` (the
    words the user typed: ``["stagegym", "train", "sac", "--task", ...]``), not the
    arguments the wrapper handed the trainer's ``main``."""
    token = _INVOKED_AS.set(tuple(command))
    try:
        yield
    finally:
        _INVOKED_AS.reset(token)


def resume_command(prog: str, argv: Sequence[str] | None = None) -> str:
    """The shell command that resumes the run a trainer was started for: the command as it
    was typed (see :func:`invoked_as`; ``sys.argv`` when ``argv`` is ``None``, a console
    script such as ``demo3-train`` by its name, ``python -m ...`` as ``prog``), with
    ``--resume`` added unless it is there.

    Example:
        >>> resume_command("python -m demo3_agent.train", ["--task", "Toy Pick", "--steps=300"])
        "python -m demo3_agent.train --task 'Toy Pick' --steps=300 --resume"
    """
    typed = _INVOKED_AS.get()
    if typed is not None:
        words = list(typed)
    elif argv is not None:
        words = [*prog.split(), *argv]
    else:
        script = Path(sys.argv[0]).name
        base = prog.split() if not script or script.endswith(".py") else [script]
        words = [*base, *sys.argv[1:]]
    if "--resume" not in words:
        words.append("--resume")
    return shlex.join(words)


def _close_progress_bars() -> None:
    """Close the tqdm bars a stopped run left open (each prints its last state and ends
    its line)."""
    from tqdm import tqdm

    for bar in list(getattr(tqdm, "_instances", ())):
        bar.close()


def training_main(
    parser: argparse.ArgumentParser,
    config_class: type,
    train: Callable[..., dict[str, Any]],
    outputs: Sequence[str],
    detail: Callable[[dict[str, Any]], str] | None = None,
    argv: list[str] | None = None,
) -> int:
    """A trainer's command line: parse ``argv`` into ``config_class`` (a bad value is a usage
    error), ``train(cfg, resume=..., progress=...)``, print :func:`run_summary` (with
    ``detail(results)``) and which of the ``outputs`` (names in the run folder, folders
    ending in ``/``) the run wrote; the exit status (1, with the message,
    for the run-folder problems of :func:`stagegym.dataclass_cli.training_errors`).

    Ctrl-C (``KeyboardInterrupt``) stops the run without a traceback: one line on stderr
    says it stopped and gives the command that resumes it (:func:`resume_command`; the
    checkpoints written so far are kept, a checkpoint being written is dropped), and the
    exit status is 130, as a shell reports a process stopped by SIGINT."""
    cfg, args = parse_config(parser, config_class, argv)
    try:
        with training_errors(parser) as failed:
            results = train(cfg, resume=args.resume, progress=not args.no_progress)
    except KeyboardInterrupt:
        _close_progress_bars()  # each ends its line: the message starts its own
        print(
            f"{parser.prog}: stopped by Ctrl-C; resume the run in "
            f"{Path(cfg.run_dir) / cfg.name} with: {resume_command(parser.prog, argv)}",
            file=sys.stderr,
        )
        return 130
    if failed:
        return failed.code
    print(run_summary(results, detail(results) if detail else ""))
    run_dir = Path(cfg.run_dir) / cfg.name
    written = [name for name in outputs if (run_dir / name).exists()]
    print(f"results in {run_dir}: {', '.join(written)}")
    return 0
