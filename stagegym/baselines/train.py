"""Train an SB3 baseline (SAC or PPO) on a StageGym task: ``python -m stagegym.baselines.train``.

The policy is SB3's ``MultiInputPolicy``: a NatureCNN per ``rgb_*`` camera (SB3's
``VecTransposeImage`` turns the HWC uint8 images channel-first) and a flatten of the vector
keys, or only the vector keys with ``--obs state`` (the env made with ``obs_mode="state",
cameras=()``). ``--learned-reward true`` wraps the training env in
:class:`~stagegym.wrappers.DiscriminatorRewardWrapper` with the task's demos; evaluation
always runs on the plain env, so ``eval/return`` is the stage-reward return either way.
``--demos-in-buffer true`` (SAC) gives SAC a
:class:`~stagegym.baselines.buffers.DemoMixReplayBuffer` holding the same demos, from which
``--demo-ratio`` of every batch is drawn (RLPD's symmetric sampling); with the learned reward
too, the demo transitions are relabelled with the learner's current dense reward after each of
its updates.

Every ``eval_every`` env steps (and at the end of the budget) :class:`EvalCheckpointCallback`
evaluates the deterministic policy with :func:`stagegym.evaluation.evaluate_policy` on fixed
seeds, logs ``eval/*``, and commits a checkpoint (model, SAC's replay buffer, the reward
learner, the curve) together with ``results.json`` and ``success.png``. ``--resume``
continues from the last checkpoint to the (possibly raised) ``--steps`` budget (the demos of
``--demos-in-buffer`` come back with the replay buffer, or are loaded again without it):
what a killed run logged after its checkpoint is cut from ``progress.csv`` (rows with
``time/total_timesteps`` past the checkpoint's step) and logged again. The checkpoint before
the latest is kept as ``checkpoint.prev/``, which a resume falls back to, with a warning, when
a file of the latest is unreadable. One trainer at a time holds the run folder
(:mod:`stagegym.runlock`).

SB3 reads ``model.zip`` and ``replay_buffer.pkl`` with (cloud)pickle, which runs whatever code
a file carries; so a resume only opens the ones this run wrote: their sha256 digests are
recorded in ``checkpoint/digests.json`` as they are written and checked before they are
loaded (:func:`check_digest`; a file without a matching digest is refused, naming it). This
guards against a file swapped into a run folder, not a whole folder made by someone else.

Outputs in ``<run-dir>/<run-name>/``: ``config.json``, ``progress.csv`` (one row per step, see
:mod:`stagegym.csvlog`) and ``tb/`` (SB3's logger: ``train/*``, ``eval/*``, ``reward/*``,
``rollout/*``), ``checkpoint/`` and ``checkpoint.prev/``,
``videos/eval_<step>.mp4`` (image observations), ``results.json`` and ``success.png``.

Example (a few seconds on one CPU thread):
    >>> import tempfile
    >>> from stagegym.baselines.config import BaselineConfig
    >>> cfg = BaselineConfig(task="ToyPickPlace", obs="state", steps=200, learning_starts=100,
    ...                      eval_every=100, eval_episodes=1, run_dir=tempfile.mkdtemp())
    >>> results = train(cfg, progress=False)
    >>> results["method"], [point["step"] for point in results["curve"]], results["complete"]
    ('sac', [100, 200], True)
"""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from stagegym.extras import missing_extra, require

try:
    import torch
except ImportError as exc:  # not in the core install
    raise missing_extra("torch", "baselines", __name__, exc) from exc
try:
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.buffers import DictReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import (
        KVWriter,
        Logger,
        filter_excluded_keys,
        make_output_format,
    )
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv
except ImportError as exc:  # pragma: no cover - depends on the install
    raise missing_extra("stable_baselines3", "baselines", __name__, exc) from exc
from tqdm.auto import tqdm

import stagegym
from stagegym.atomic import write_json
from stagegym.baselines.buffers import DemoMixReplayBuffer
from stagegym.baselines.config import MIN_IMAGE_SIZE, BaselineConfig
from stagegym.checkpoints import load_latest, read_json, reading
from stagegym.core import is_image_key
from stagegym.csvlog import CSVLog
from stagegym.dataclass_cli import training_parser
from stagegym.devices import configure_process, describe_device, resolve_device
from stagegym.errors import CheckpointError
from stagegym.evaluation import (
    RESULTS_FILE,
    evaluate_policy,
    plot_success,
    read_results,
    scalar_metrics,
    write_results,
)
from stagegym.runlock import RunLock
from stagegym.training import (
    RunClock,
    check_same_run,
    checkpoint_path,
    eval_seed,
    nothing_to_resume,
    refuse_earlier_run,
    run_results,
    training_main,
)
from stagegym.training import load_demos as _load_demos
from stagegym.training import make_env as _make_env
from stagegym.wrappers import DiscriminatorRewardWrapper

__all__ = [
    "DIGESTS_FILE",
    "EvalCheckpointCallback",
    "build_model",
    "build_parser",
    "check_digest",
    "eval_seed",
    "load_demos",
    "main",
    "make_env",
    "train",
    "write_digests",
]

CHECKPOINT_DIR = "checkpoint"
#: the sha256 of each pickled file of a checkpoint folder, written with them
DIGESTS_FILE = "digests.json"
#: the files of a checkpoint folder SB3 can only read by unpickling them
_PICKLED = ("model.zip", "replay_buffer.pkl")
# config fields a resumed run must share with the run it continues
_IDENTITY = (
    "algo",
    "learned_reward",
    "demos_in_buffer",
    "task",
    "seed",
    "obs",
    "image_size",
    "net_arch",
)


def make_env(cfg: BaselineConfig, **overrides: Any) -> gym.Env:
    """The task as the policy sees it (:func:`stagegym.training.make_env`), refused when its
    images are too small for SB3's NatureCNN."""
    env = _make_env(cfg, **overrides)
    for key, space in env.observation_space.spaces.items():
        if is_image_key(key) and min(space.shape[:2]) < MIN_IMAGE_SIZE:
            raise ValueError(
                f"{cfg.task}: observation {key!r} is {space.shape[0]}x{space.shape[1]} px; "
                f"SB3's NatureCNN needs at least {MIN_IMAGE_SIZE} px (set image_size)"
            )
    return env


def load_demos(cfg: BaselineConfig, env: gym.Env, progress: bool = False) -> list[Any]:
    """The demos for the learned reward and ``demos_in_buffer``, rendered with the env's
    cameras and image size (:func:`stagegym.training.load_demos`)."""
    base = env.unwrapped
    return _load_demos(cfg, image_size=base.image_size, cameras=base.cameras, progress=progress)


def build_model(cfg: BaselineConfig, vec_env: DummyVecEnv) -> BaseAlgorithm:
    """A fresh SAC or PPO model with the config's hyperparameters, seeded with ``cfg.seed``."""
    common = dict(
        policy="MultiInputPolicy",
        env=vec_env,
        learning_rate=cfg.learning_rate,
        batch_size=cfg.algo_batch_size,
        gamma=cfg.gamma,
        policy_kwargs={"net_arch": cfg.algo_net_arch},
        seed=cfg.seed,
        device=resolve_device(cfg.device),
        verbose=0,
    )
    if cfg.algo == "sac":
        buffer: dict[str, Any] = {}
        if cfg.demos_in_buffer:
            # the demos themselves are added afterwards (add_demos): kwargs go into model.zip
            buffer = dict(
                replay_buffer_class=DemoMixReplayBuffer,
                replay_buffer_kwargs={"demo_ratio": cfg.demo_ratio},
            )
        return SAC(
            **common,
            # a buffer larger than the budget is never filled, but it is pickled whole
            buffer_size=min(cfg.buffer_size, cfg.steps),
            learning_starts=cfg.learning_starts,
            tau=cfg.tau,
            train_freq=cfg.train_freq,
            gradient_steps=cfg.gradient_steps,
            ent_coef=cfg.ent_coef,
            **buffer,
        )
    return PPO(
        **common,
        n_steps=cfg.n_steps,
        n_epochs=cfg.n_epochs,
        gae_lambda=cfg.gae_lambda,
        clip_range=cfg.clip_range,
        ent_coef=0.0 if cfg.ent_coef == "auto" else float(cfg.ent_coef),
    )


def _grow_replay_buffer(model: SAC, capacity: int) -> None:
    """Give a resumed SAC run whose budget was raised a replay buffer sized for it (a
    :class:`DemoMixReplayBuffer` keeps its demos and ratio; only the online part grows)."""
    old = model.replay_buffer
    if old is None or old.buffer_size >= capacity or not isinstance(old, DictReplayBuffer):
        return
    demo_mix = isinstance(old, DemoMixReplayBuffer)
    extra = {"demo_ratio": old.demo_ratio} if demo_mix else {}
    new = (DemoMixReplayBuffer if demo_mix else DictReplayBuffer)(
        capacity,
        old.observation_space,
        old.action_space,
        device=old.device,
        n_envs=old.n_envs,
        handle_timeout_termination=old.handle_timeout_termination,
        **extra,
    )
    if demo_mix:
        new.copy_demos_from(old)
    # oldest first, so that the ring buffer keeps overwriting in arrival order
    order = np.roll(np.arange(old.buffer_size), -old.pos) if old.full else np.arange(old.pos)
    for key in old.observations:
        new.observations[key][: len(order)] = old.observations[key][order]
        new.next_observations[key][: len(order)] = old.next_observations[key][order]
    for name in ("actions", "rewards", "dones", "timeouts"):
        getattr(new, name)[: len(order)] = getattr(old, name)[order]
    new.pos, new.full = len(order) % capacity, len(order) >= capacity
    model.replay_buffer = new


class _CSVLogFormat(KVWriter):
    """SB3's logger writing to a :class:`~stagegym.csvlog.CSVLog`: one row per dumped step
    (SAC's ``dump_logs`` and the evaluation's dump at one step share it), the step in
    ``time/total_timesteps``, the rows of the run it resumes kept up to its checkpoint."""

    def __init__(self, path: Path, keep_until: int) -> None:
        self.log = CSVLog(path, step_key="time/total_timesteps", keep_until=keep_until)

    def write(
        self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0
    ) -> None:
        self.log.log(step, filter_excluded_keys(key_values, key_excluded, "csv"))

    def close(self) -> None:
        self.log.close()


def _make_logger(run_dir: Path, keep_until: int) -> Logger:
    """SB3's logger to ``progress.csv`` (cut to ``keep_until``) and ``tb/``."""
    csv_format = _CSVLogFormat(run_dir / "progress.csv", keep_until)
    require("tensorboard", "baselines", "the SB3 baselines' tb/ logs")
    tensorboard = make_output_format("tensorboard", str(run_dir / "tb"))
    return Logger(str(run_dir), [csv_format, tensorboard])


def _checkpoint_files(
    folder: Path, cfg: BaselineConfig, build: Any
) -> tuple[dict[str, Any], BaseAlgorithm | None]:
    """The state and model of a checkpoint folder (``None`` for a complete run: its model
    is not needed); ``build()`` makes the envs, once, only when the model is loaded."""
    state = read_json(folder / "state.json")
    with reading(folder / "state.json", "checkpoint state"):
        state["step"], state["curve"] = int(state["step"]), list(state["curve"])
    if state["step"] >= cfg.steps:
        return state, None
    check_digest(folder / "model.zip")
    vec_env, wrapper = build()
    algo = SAC if cfg.algo == "sac" else PPO
    with reading(folder / "model.zip", "SB3 model"):
        model = algo.load(folder / "model.zip", env=vec_env, device=resolve_device(cfg.device))
    buffer = folder / "replay_buffer.pkl"
    if cfg.algo == "sac" and buffer.exists():
        check_digest(buffer)
        with reading(buffer, "replay buffer"):
            model.load_replay_buffer(buffer)
        _grow_replay_buffer(model, min(cfg.buffer_size, cfg.steps))
    if wrapper is not None and (folder / "reward.pt").exists():
        with reading(folder / "reward.pt", "reward learner"):
            wrapper.load(folder / "reward.pt")
    return state, model


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_digests(folder: Path) -> Path:
    """Record the sha256 of the pickled files of the checkpoint folder ``folder`` (those
    present of ``model.zip`` and ``replay_buffer.pkl``) in ``folder/digests.json``."""
    digests = {name: _sha256(folder / name) for name in _PICKLED if (folder / name).exists()}
    return write_json(folder / DIGESTS_FILE, {"sha256": digests})


def check_digest(path: Path) -> None:
    """Refuse, with a :class:`~stagegym.checkpoints.CheckpointError` naming ``path``, to go on
    unless ``path``'s sha256 is the one the run recorded beside it when it wrote it
    (``digests.json``): SB3 unpickles these files, and unpickling runs any code a file
    carries, so only a file the run itself wrote is opened."""
    path = Path(path)
    record = path.parent / DIGESTS_FILE
    refused = (
        f"{path}: refused: SB3 reads this file by unpickling it, which can run any code it "
        "carries, so only files this run wrote are opened, and"
    )
    if not record.exists():
        raise CheckpointError(
            f"{refused} there is no {DIGESTS_FILE} beside it (the run did not write it, or a "
            "StageGym before digests did); start the run over (another --run-name)"
        )
    with reading(record, "digest file"):
        expected = read_json(record)["sha256"].get(path.name)
    if expected is None:
        raise CheckpointError(f"{refused} {record} records no digest for it")
    with reading(path, "checkpoint file"):
        actual = _sha256(path)
    if actual != expected:
        raise CheckpointError(
            f"{refused} its sha256 {actual[:16]}... differs from the {expected[:16]}... the run "
            f"recorded in {record} (changed or replaced since it was written)"
        )


class EvalCheckpointCallback(BaseCallback):
    """Evaluates every ``cfg.eval_every`` env steps and commits checkpoint + results.

    Also logs each finished training episode's ``train/episode_success`` and
    ``train/episode_max_stage`` and, with the learned reward, ``reward/*`` (the learned term,
    the discriminators' updates, loss and per-stage accuracy).

    SAC stores the step's transition and trains after ``on_step``, so its checkpoint waits
    for the next rollout (or the end of training): resuming then repeats nothing and loses
    nothing. PPO's rollout buffer is not saved (it is on-policy); it checkpoints at once.
    """

    def __init__(
        self,
        cfg: BaselineConfig,
        run_dir: Path,
        eval_env: gym.Env,
        state: dict[str, Any],
        *,
        reward_wrapper: DiscriminatorRewardWrapper | None = None,
        progress: bool = True,
    ) -> None:
        super().__init__()
        self.cfg = cfg
        self.run_dir = run_dir
        self.eval_env = eval_env
        self.state = state
        self.reward_wrapper = reward_wrapper
        self.progress = progress
        self.spec = stagegym.get_spec(cfg.task)
        self.clock = RunClock(first_step=state["step"])
        self._pending = False
        self._bar: tqdm | None = None

    # ---------------------------------------------------------------- SB3 hooks
    def _on_training_start(self) -> None:
        self._bar = tqdm(
            total=self.cfg.steps,
            initial=self.model.num_timesteps,
            desc=f"{self.cfg.method} {self.spec.name}",
            disable=not self.progress,
        )

    def _on_step(self) -> bool:
        step = self.num_timesteps
        if self._bar is not None:
            self._bar.update(step - self._bar.n)
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if "learned_reward" in info:
                self.logger.record_mean("reward/learned_term", info["learned_reward"])
            if done:
                self.logger.record_mean("train/episode_success", float(info["success"]))
                self.logger.record_mean("train/episode_max_stage", float(info["max_stage"]))
        if step % self.cfg.eval_every == 0 or step >= self.cfg.steps:
            self._evaluate(step)
            if self.cfg.algo == "ppo":
                self._commit()
        # SAC's learn() stops at the budget itself; PPO would finish its rollout past it
        return self.cfg.algo == "sac" or step < self.cfg.steps

    def _on_rollout_start(self) -> None:
        if self._pending:
            self._commit()

    def _on_training_end(self) -> None:
        if self._pending:
            self._commit()
        if self._bar is not None:
            self._bar.close()

    # ---------------------------------------------------------------- work
    def _evaluate(self, step: int) -> None:
        model = self.model
        video = None
        if self.cfg.save_video and self.cfg.obs == "rgb":
            video = self.run_dir / "videos" / f"eval_{step}.mp4"
        result = evaluate_policy(
            lambda obs, t: model.predict(obs, deterministic=True)[0],
            self.eval_env,
            self.cfg.eval_episodes,
            seed=eval_seed(self.cfg),
            video_path=video,
        )
        result["step"] = step
        self.state["curve"].append(result)
        self.state["step"] = step
        for key, value in scalar_metrics(result, "eval").items():
            self.logger.record(key, value)
        if self.reward_wrapper is not None:
            learner = self.reward_wrapper.learner
            self.logger.record("reward/updates", learner.num_updates)
            for key, value in learner.last_stats.items():
                self.logger.record(f"reward/{key}", value)
        self.logger.record("time/total_timesteps", step, exclude="tensorboard")
        self.logger.dump(step)
        if self._bar is not None:
            self._bar.set_postfix(success=result["success_rate"], stage=result["max_stage"])
        self._pending = True

    def hours_per_100k(self) -> float:
        """Wall-clock hours per 100k env steps of this process (evaluations included)."""
        return self.clock.hours_per_100k(self.state["step"])

    def _commit(self) -> None:
        self._pending = False
        self.state["step"] = self.model.num_timesteps
        self.state["hours_per_100k"] = self.hours_per_100k()
        if self.cfg.checkpoint:
            self._save_checkpoint()
        write_results(self.run_dir, build_results(self.cfg, self.state, self.model.device))
        plot_success(
            self.state["curve"],
            self.run_dir / "success.png",
            f"{self.spec.name} ({self.cfg.method}, seed {self.cfg.seed})",
            self.spec.num_stages,
            label=self.cfg.method,
        )

    def _save_checkpoint(self) -> None:
        """Write a full checkpoint folder, then swap it in; the one it replaces becomes
        ``checkpoint.prev`` (a crash, or a file found corrupt later, falls back to it)."""
        with checkpoint_path(self.run_dir / CHECKPOINT_DIR, directory=True) as tmp:
            self.model.save(tmp / "model.zip")
            if self.cfg.algo == "sac" and self.cfg.save_replay_buffer:
                self.model.save_replay_buffer(tmp / "replay_buffer.pkl")
            write_digests(tmp)  # what a resume checks before unpickling them
            if self.reward_wrapper is not None:
                self.reward_wrapper.save(tmp / "reward.pt", buffers=True)
            write_json(tmp / "state.json", self.state)


def build_results(
    cfg: BaselineConfig, state: dict[str, Any], device: torch.device
) -> dict[str, Any]:
    """The ``results.json`` content (:func:`stagegym.training.run_results` + the switches
    and ``config``)."""
    hours = state.get("hours_per_100k")
    return {
        **run_results(cfg, cfg.method, state, hours, describe_device(device)),
        "algo": cfg.algo,
        "learned_reward": cfg.learned_reward,
        "demos_in_buffer": cfg.demos_in_buffer,
        "config": cfg.to_dict(),
    }


def _training_env(
    cfg: BaselineConfig, progress: bool
) -> tuple[DummyVecEnv, DiscriminatorRewardWrapper | None, list[Any] | None]:
    """The training vec env, its reward wrapper (learned reward) and the demos (if used)."""
    env: gym.Env = make_env(cfg)
    wrapper = None
    demos = None
    if cfg.learned_reward or cfg.demos_in_buffer:
        demos = load_demos(cfg, env, progress=progress)
    if cfg.learned_reward:
        wrapper = DiscriminatorRewardWrapper(
            env,
            demos=demos,
            beta=cfg.beta,
            device=cfg.device,
            seed=cfg.seed,
            num_threads=cfg.threads or None,
        )
        env = wrapper
    monitored = Monitor(env)
    return DummyVecEnv([lambda: monitored]), wrapper, demos


def _learned_demo_reward(learner: Any, chunk: int = 1024) -> Any:
    """The learner's dense reward for demo transitions, as the wrapper gives it online."""

    def reward(next_obs: dict[str, np.ndarray], stages: np.ndarray) -> np.ndarray:
        stage = np.rint(stages).astype(np.int64)
        out = [
            learner.reward(
                {k: next_obs[k][i : i + chunk] for k in learner.keys}, stage[i : i + chunk]
            )[0]
            for i in range(0, len(stage), chunk)
        ]
        return np.concatenate(out) if out else np.zeros(0)

    return reward


def _attach_demos(
    model: SAC,
    cfg: BaselineConfig,
    demos: list[Any] | None,
    wrapper: DiscriminatorRewardWrapper | None,
) -> None:
    """Fill the demo part of a ``demos_in_buffer`` run's replay buffer (unless a resumed
    buffer brought it back) and, with the learned reward, relabel it after each update."""
    buffer = model.replay_buffer
    if not isinstance(buffer, DemoMixReplayBuffer):
        raise TypeError(
            f"demos_in_buffer: the model's replay buffer is a {type(buffer).__name__}, not a "
            "DemoMixReplayBuffer (a checkpoint of a run without demos_in_buffer?)"
        )
    buffer.demo_ratio = cfg.demo_ratio
    if buffer.demo_size == 0:
        buffer.add_demos(demos or [])
    if wrapper is not None:
        learner = wrapper.learner
        buffer.set_demo_reward(_learned_demo_reward(learner), version=lambda: learner.num_updates)


def train(cfg: BaselineConfig, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Train to ``cfg.steps`` env steps; returns the results (also in ``results.json``).

    ``resume=True`` continues the run in ``run_dir/name`` from its last checkpoint (a
    complete run is returned as it is); without it a folder holding a run is an error.
    Raises :class:`~stagegym.runlock.RunLockedError` while another trainer holds the folder
    and :class:`~stagegym.checkpoints.CheckpointError` when no checkpoint can be read.
    """
    run_dir = Path(cfg.run_dir) / cfg.name
    with RunLock(run_dir):
        return _train(cfg, run_dir, resume=resume, progress=progress)


def _train(cfg: BaselineConfig, run_dir: Path, *, resume: bool, progress: bool) -> dict[str, Any]:
    latest = run_dir / CHECKPOINT_DIR
    folders = [latest, run_dir / (CHECKPOINT_DIR + ".prev")]
    has_checkpoint = any(f.exists() for f in folders)
    refuse_earlier_run(run_dir, [*folders, run_dir / RESULTS_FILE], resume)
    if resume:
        check_same_run(cfg, run_dir, _IDENTITY)
    if resume and not has_checkpoint and (run_dir / RESULTS_FILE).exists():
        raise FileNotFoundError(
            f"--resume: {run_dir} has {RESULTS_FILE} but no checkpoint (checkpoint=false?)"
        )
    if resume and not has_checkpoint:
        nothing_to_resume(run_dir)
    configure_process(cfg.device, threads=cfg.threads, keep_memory=cfg.keep_freed_memory)
    built: list[Any] = []

    def build() -> tuple[DummyVecEnv, DiscriminatorRewardWrapper | None]:
        if not built:  # the envs (and demos) are made once, and not for a complete run
            built.extend(_training_env(cfg, progress))
        return built[0], built[1]

    state: dict[str, Any] = {"step": 0, "curve": [], "hours_per_100k": None}
    model = None
    if has_checkpoint:
        (state, model), _ = load_latest(
            latest, lambda f: _checkpoint_files(f, cfg, build), candidates=folders[2:]
        )
        if model is None:  # complete
            return read_results(run_dir)
    write_json(run_dir / "config.json", cfg.to_dict())
    vec_env, wrapper = build()
    demos = built[2]
    eval_env = make_env(cfg)
    if model is None:
        model = build_model(cfg, vec_env)
    else:
        # the results of the checkpoint, not of what a killed run evaluated after it
        write_results(run_dir, build_results(cfg, state, model.device))
        # fresh env episodes and RNG streams for the continued part, still fixed by the seed
        model.set_random_seed(cfg.seed + model.num_timesteps)
    if cfg.demos_in_buffer:
        _attach_demos(model, cfg, demos, wrapper)
    model.set_logger(_make_logger(run_dir, keep_until=state["step"] if has_checkpoint else -1))
    callback = EvalCheckpointCallback(
        cfg, run_dir, eval_env, state, reward_wrapper=wrapper, progress=progress
    )
    model.learn(
        total_timesteps=cfg.steps - model.num_timesteps,
        callback=callback,
        reset_num_timesteps=not has_checkpoint,
    )
    write_results(run_dir, build_results(cfg, state, model.device))
    model.logger.close()
    vec_env.close()
    eval_env.close()
    return read_results(run_dir)  # what results.json holds, as for a finished run


# --------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    """One ``--flag`` per :class:`BaselineConfig` field (its docstring is the help)."""
    return training_parser(
        "python -m stagegym.baselines.train", __doc__.splitlines()[0], BaselineConfig
    )


def main(argv: list[str] | None = None) -> int:
    """The command line; prints a summary of the run (exit status 1 for a run-folder problem)."""
    outputs = ("results.json", "success.png", "progress.csv", "videos/", "tb/", "checkpoint/")
    return training_main(build_parser(), BaselineConfig, train, outputs, argv=argv)


if __name__ == "__main__":
    raise SystemExit(main())
