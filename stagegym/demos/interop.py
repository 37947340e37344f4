"""Interoperability: import ManiSkill trajectory files, export to Minari and robomimic.

- :func:`import_maniskill` reads the ``.h5`` + ``.json`` pair that ManiSkill's motion
  planners and ``RecordEpisode`` write (``traj_<i>/{actions, env_states, ...}``, a JSON
  sidecar with ``env_info`` and per-episode seeds and control modes) and writes a StageGym demo
  file for the matching task. Observations, stage rewards and our ``states`` come from
  putting each recorded ManiSkill env state into our env; one StageGym step spans
  ``action_repeat`` ManiSkill steps.
- :func:`export_minari` writes a dataset into Minari's local store (``$MINARI_DATASETS_PATH``
  or ``~/.minari/datasets``) so that ``minari.load_dataset(id)`` reads it, with the env's
  ``info`` of every step (stage, stage flags, success) from a replay. Minari is optional:
  ``pip install 'stagegym[minari]'``. Minari's HDF5 storage encodes images as JPEG.
- :func:`export_robomimic` writes a file that robomimic's ``SequenceDataset`` and
  ``get_env_metadata_from_dataset`` read: rendered observations split into ``obs`` and
  ``next_obs`` (``T`` rows each), ``dones``, ``data.attrs["env_args"]`` and ``mask/train``,
  ``mask/valid``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stagegym.atomic import check_output_file, ensure_free_space
from stagegym.core import is_image_key
from stagegym.demos.format import AtomicH5, check_self_contained
from stagegym.demos.loading import load
from stagegym.errors import DemoFormatError, DemoNotFoundError

__all__ = [
    "MINARI_INFO_KEYS",
    "ROBOMIMIC_GYM_TYPE",
    "export_minari",
    "export_robomimic",
    "import_maniskill",
]


# ----------------------------------------------------------------------------- Minari
#: the ``info`` entries the Minari export keeps (``is_success`` repeats ``success``, ``seed``
#: is the episode's own attribute)
MINARI_INFO_KEYS = ("stage", "success", "max_stage", "stage_flags")


def export_minari(
    source: str | os.PathLike[str],
    dataset_id: str,
    *,
    description: str | None = None,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
    progress: bool = False,
) -> Any:
    """Export the demo file (or task id) ``source`` as the Minari dataset ``dataset_id``
    (e.g. ``"stagegym/ToyPickPlace/expert-v0"``); returns the ``MinariDataset``.

    Episodes keep their seeds, observations (a dict per key), actions, rewards, terminations
    and truncations; the env spec carries the recording kwargs, so
    ``dataset.recover_environment()`` makes the same env (after ``import stagegym``).
    ``infos`` hold, for the reset and every step (``T + 1`` rows, as Minari's
    ``DataCollector`` records them), the env's ``stage``, ``success``, ``max_stage`` and
    ``stage_flags/<name>``: a demo file stores only the stage rewards, so the flags come
    from replaying each episode (states restored where the simulator drifts, without
    cameras). ``author`` defaults to ``"StageGym"``, ``description`` to a line naming the
    task and the file's ``source`` and ``created`` time.
    """
    try:
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError as exc:
        raise ImportError(
            f"export to Minari needs the minari package ({exc}); "
            "install it with: pip install 'stagegym[minari]'"
        ) from exc
    import gymnasium as gym

    import stagegym  # noqa: F401 - registers the ids

    with load(source, render=False) as recorded:  # the recording's own time, not the render's
        created = recorded.created
    ds = load(source, progress=progress)
    spec = dataclasses.replace(gym.spec(ds.env_id), kwargs=dict(ds.env_kwargs))
    buffers = [
        EpisodeBuffer(
            id=i,
            seed=int(episode.seed),
            observations=episode.observations,
            actions=episode.actions,
            rewards=np.asarray(episode.rewards, np.float64),
            terminations=episode.terminations,
            truncations=episode.truncations,
            infos=infos,
        )
        for i, (episode, infos) in enumerate(zip(ds, _replayed_infos(ds), strict=True))
    ]
    with warnings.catch_warnings():
        # Minari recommends an email and a permalink for published datasets; a local export
        # need not have them, and the advice would repeat on every call.
        warnings.filterwarnings("ignore", message=r".* is set to None", category=UserWarning)
        return minari.create_dataset_from_buffers(
            dataset_id=dataset_id,
            buffer=buffers,
            env=spec,
            algorithm_name=ds.source,
            author=author or "StageGym",
            author_email=author_email,
            code_permalink=code_permalink,
            description=description
            or (
                f"{len(ds)} StageGym demonstrations of {ds.env_id} from {ds.source}, "
                f"recorded {created}"
            ),
            observation_space=ds.observation_space,
            action_space=ds.action_space,
        )


def _replayed_infos(ds: Any) -> list[dict[str, Any]]:
    """Per episode of ``ds``: :data:`MINARI_INFO_KEYS` of the env's ``info`` as arrays of
    ``T + 1`` rows (``stage_flags`` a dict of them), from a camera-less replay."""
    import gymnasium as gym

    from stagegym.demos.generate import COMPACT_KWARGS
    from stagegym.demos.replay import replay_in_file

    env = gym.make(ds.env_id, **{**ds.env_kwargs, **COMPACT_KWARGS})
    try:
        out = []
        for episode in ds:
            infos = replay_in_file(env, episode, ds.path).infos
            row: dict[str, Any] = {
                k: np.asarray([info[k] for info in infos])
                for k in MINARI_INFO_KEYS
                if k != "stage_flags"
            }
            row["stage_flags"] = {
                name: np.asarray([info["stage_flags"][name] for info in infos], bool)
                for name in infos[0]["stage_flags"]
            }
            out.append(row)
        return out
    finally:
        env.close()


# ----------------------------------------------------------------------------- robomimic
#: ``robomimic.envs.env_base.EnvType.GYM_TYPE``: robomimic's env type for a Gymnasium env
#: (1 is robosuite, 3 iGibson); ``env_name`` is then the Gymnasium id
ROBOMIMIC_GYM_TYPE = 2


def export_robomimic(
    source: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    cameras: Sequence[str] | None = None,
    image_size: int | None = None,
    obs_mode: str | None = None,
    valid_fraction: float = 0.1,
    split_seed: int = 0,
    progress: bool = False,
) -> Path:
    """Write the demo file (or task id) ``source`` as a robomimic dataset at ``out``.

    Observations are rendered as :func:`~stagegym.demos.loading.load` renders them (a
    compact file at the task's cameras and image size, or ``cameras``/``image_size``);
    ``obs_mode`` picks the observations written: ``"rgb"`` (cameras and ``proprio``, plus
    ``goal`` where the task has one), ``"state"`` (``proprio`` and the privileged ``state``,
    nothing rendered) or ``"rgb+state"`` (all of them); default: the recorded ones, or
    ``"rgb"`` for a compact file. Per
    episode ``data/demo_<i>`` holds ``obs/<key>`` (our rows ``0 .. T-1``) and
    ``next_obs/<key>`` (rows ``1 .. T``), ``actions``, ``rewards`` (the stage rewards),
    ``dones`` (1 where the episode terminated or was truncated, always at its last step),
    ``states`` (the simulator state before each action) when recorded, and attributes
    ``num_samples``, ``seed``, ``success``, ``max_stage``. ``data`` carries ``total`` and
    ``env_args`` (JSON ``{"env_name": <Gymnasium id>, "type": 2, "env_kwargs": ...}``,
    robomimic's gym type); ``mask/train`` and ``mask/valid`` split the demos
    (``valid_fraction`` of them, drawn with ``split_seed``). Written atomically.

    Example:
        >>> import h5py, tempfile, pathlib
        >>> out = pathlib.Path(tempfile.mkdtemp()) / "toy_robomimic.hdf5"
        >>> _ = export_robomimic("ToyPickPlace", out)  # at the task's cameras and image size
        >>> with h5py.File(out) as f:
        ...     demo = f["data/demo_0"]
        ...     T = demo.attrs["num_samples"]
        ...     (demo["obs/rgb_top"].shape == (T, 64, 64, 3), demo["next_obs/proprio"].shape[0]
        ...      == T, int(demo["dones"][-1]), sorted(f["mask"]))
        (True, True, 1, ['train', 'valid'])
        >>> state = out.with_name("toy_state.hdf5")
        >>> _ = export_robomimic("ToyPickPlace", state, obs_mode="state")  # no camera rendered
        >>> with h5py.File(state) as f:
        ...     sorted(f["data/demo_0/obs"])
        ['proprio', 'state']
    """
    if not 0.0 <= valid_fraction < 1.0:
        raise ValueError(f"valid_fraction must be in [0, 1), got {valid_fraction}")
    check_output_file(out)  # before the source is rendered, not after
    with (
        load(
            source, cameras=cameras, image_size=image_size, obs_mode=obs_mode, progress=progress
        ) as ds,
        AtomicH5(out) as f,
    ):
        env_args = {"env_name": ds.env_id, "type": ROBOMIMIC_GYM_TYPE, "env_kwargs": ds.env_kwargs}
        names = [f"demo_{i}" for i in range(len(ds))]
        order = np.random.default_rng(split_seed).permutation(len(names))
        valid = {names[i] for i in order[: round(valid_fraction * len(names))]}
        f.attrs["exported_from"] = str(source)
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps(env_args)
        data.attrs["total"] = int(ds.total_steps)
        for name, episode in zip(names, ds, strict=True):
            # HDF5 writes that hit a full disk crash the process: check before each demo
            ensure_free_space(out, _robomimic_demo_bytes(episode), f"data/{name}")
            _write_robomimic_demo(data.create_group(name), episode)
        for split, members in (
            ("train", [n for n in names if n not in valid]),
            ("valid", [n for n in names if n in valid]),
        ):
            f.create_dataset(f"mask/{split}", data=np.array(members, dtype="S"))
    return Path(out)


def _robomimic_demo_bytes(episode: Any) -> int:
    """An upper bound on what :func:`_write_robomimic_demo` adds (uncompressed sizes): the
    demo file's arrays, the observations again as ``next_obs``, and ``dones``."""
    from stagegym.demos.writer import episode_nbytes

    observations = sum(np.asarray(v).nbytes for v in episode.observations.values())
    terminations = np.asarray(episode.terminations).nbytes
    return episode_nbytes(episode) + observations + terminations + 8 * len(episode.rewards)


def _write_robomimic_demo(group: Any, episode: Any) -> None:
    # the demo writer's dataset layout (image chunks, compression) for the same arrays
    from stagegym.demos.writer import _write as write_dataset

    for key, values in episode.observations.items():
        image = is_image_key(key)
        write_dataset(group, f"obs/{key}", values[:-1], image=image)
        write_dataset(group, f"next_obs/{key}", values[1:], image=image)
    dones = np.asarray(episode.terminations) | np.asarray(episode.truncations)
    dones[-1:] = True  # robomimic ends every demo on a done, also one cut short by hand
    write_dataset(group, "actions", np.asarray(episode.actions))
    write_dataset(group, "rewards", np.asarray(episode.rewards))
    write_dataset(group, "dones", dones.astype(np.int64))
    if episode.states is not None:
        write_dataset(group, "states", np.asarray(episode.states)[:-1])
    group.attrs["num_samples"] = int(episode.num_samples)
    group.attrs["seed"] = int(episode.seed)
    group.attrs["success"] = bool(episode.success)
    group.attrs["max_stage"] = int(episode.max_stage)


# ----------------------------------------------------------------------------- ManiSkill
def _maniskill_json(traj: Path, json_path: str | os.PathLike[str] | None) -> dict[str, Any]:
    path = Path(json_path) if json_path is not None else traj.with_suffix(".json")
    if not path.exists():
        raise DemoNotFoundError(
            f"{path}: the JSON sidecar of {traj} is missing (ManiSkill writes both; "
            "pass --json if it is elsewhere)"
        )
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DemoFormatError(f"{path}: not valid JSON ({exc})") from exc
    if "env_info" not in meta or "episodes" not in meta:
        raise DemoFormatError(f"{path}: not a ManiSkill trajectory sidecar (no env_info/episodes)")
    return meta


def import_maniskill(
    traj_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    json_path: str | os.PathLike[str] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    successful_only: bool = False,
    progress: bool = True,
) -> Path:
    """Convert a ManiSkill trajectory file into a StageGym demo file at ``out``.

    The task is the StageGym task whose ``backend_id`` is the file's ManiSkill env id; its env
    is made with ``env_kwargs`` (default compact: ``obs_mode="state"``, no cameras; render
    images later with :func:`~stagegym.demos.replay.render_file`). The file must use the
    task's control mode (``pd_ee_delta_pose`` for the Panda tasks); convert a motion-planner
    file (``pd_joint_pos``) first with ManiSkill's own tool, as the error message says.

    For each ManiSkill step ``k`` the recorded env state ``k`` is set (as ManiSkill's
    ``replay_trajectory --use-env-states`` does) and action ``k`` executed, so contacts (grasp
    flags) come from real physics steps. StageGym step ``t`` spans ManiSkill steps
    ``R t .. R t + R - 1`` (``R`` = action repeat); its observation, state and stage reward
    are taken after them, and its action is the mean of their actions (exact when the file
    already repeats actions, an approximation otherwise). A final incomplete group repeats
    its last action. ``terminations``/``truncations`` are those of the group's last step; an
    episode that ends without either is marked truncated (the recording stopped).
    """
    import gymnasium as gym
    import h5py
    from tqdm.auto import tqdm

    from stagegym.core import stage_reward
    from stagegym.demos.generate import COMPACT_KWARGS
    from stagegym.demos.writer import DemoWriter
    from stagegym.specs import TASKS

    traj = Path(traj_path)
    if not traj.exists():
        raise DemoNotFoundError(f"{traj}: no such ManiSkill trajectory file")
    check_output_file(out)
    meta = _maniskill_json(traj, json_path)
    ms_id = meta["env_info"].get("env_id")
    matches = [s for s in TASKS.values() if s.backend == "maniskill" and s.backend_id == ms_id]
    if not matches:
        known = sorted(s.backend_id for s in TASKS.values() if s.backend == "maniskill")
        raise DemoFormatError(
            f"{traj}: ManiSkill env {ms_id!r} is not behind any StageGym task (known: {known})"
        )
    spec = matches[0]
    kwargs = dict(COMPACT_KWARGS if env_kwargs is None else env_kwargs)
    env = gym.make(spec.id, **kwargs)
    base = env.unwrapped
    repeat = base.action_repeat
    try:
        f = h5py.File(traj, "r")
    except OSError as exc:
        env.close()
        raise DemoFormatError(f"{traj}: not a readable HDF5 file ({exc})") from exc
    try:
        check_self_contained(traj, f)  # a trajectory must not read other files either
    except DemoFormatError:
        f.close()
        env.close()
        raise
    writer = DemoWriter.for_env(
        out,
        env,
        mode="w",
        env_id=spec.id,
        env_kwargs=kwargs,
        source=f"maniskill:{traj.name}",
        extra_attrs={"imported_from": traj.name, "maniskill_env_id": ms_id},
    )
    try:
        for info in tqdm(meta["episodes"], desc=f"import {traj.name}", disable=not progress):
            episode = _import_episode(traj, f, info, env, repeat, stage_reward)
            if episode is not None and (episode.success or not successful_only):
                writer.add_episode(episode)
        path = writer.commit()
    except BaseException:
        writer.abort()
        raise
    finally:
        f.close()
        env.close()
    return path


def _import_episode(
    traj: Path, f: Any, info: dict[str, Any], env: Any, repeat: int, stage_reward: Any
) -> Any:
    from stagegym.demos.episode import Episode

    base = env.unwrapped
    name = f"traj_{info['episode_id']}"
    where = f"{traj}:{name}"
    if name not in f:
        raise DemoFormatError(f"{where}: listed in the JSON sidecar but missing in the .h5")
    control_mode = info.get("control_mode")
    if control_mode is not None and control_mode != base.control_mode:
        raise DemoFormatError(
            f"{where}: recorded with control mode {control_mode!r}, {base.task.id} uses "
            f"{base.control_mode!r}. Convert it first: python -m "
            f"mani_skill.trajectory.replay_trajectory --traj-path {traj} -c "
            f"{base.control_mode} -o none --save-traj --use-first-env-state"
        )
    group = f[name]
    actions = np.asarray(group["actions"], np.float32)
    if actions.ndim != 2 or actions.shape[1] != env.action_space.shape[0]:
        raise DemoFormatError(
            f"{where}: actions have shape {actions.shape}, {base.task.id} expects "
            f"(T, {env.action_space.shape[0]})"
        )
    if len(actions) == 0:
        return None
    states = _nested(group["env_states"]) if "env_states" in group else None
    terminated = np.asarray(group["terminated"], bool) if "terminated" in group else None
    truncated = np.asarray(group["truncated"], bool) if "truncated" in group else None
    seed = info.get("episode_seed", (info.get("reset_kwargs") or {}).get("seed"))
    if seed is None:
        raise DemoFormatError(f"{where}: the JSON sidecar gives no episode seed")
    env.reset(seed=int(seed))
    ms = base.maniskill_env
    names = _state_names(where, states, ms.get_state_dict()) if states is not None else None
    if states is not None:
        ms.set_state_dict(_state_at(states, names, 0))
    observations = [base.observe()]
    sim_states = [base.get_sim_state()]
    flags = base.evaluate()
    stages = [stage_reward(flags, base.stage_names)]
    success = bool(flags["success"])
    steps = -(-len(actions) // repeat)
    out_actions, terms, truncs = [], [], []
    for t in range(steps):
        group_actions = actions[t * repeat : (t + 1) * repeat]
        for j in range(repeat):
            k = t * repeat + j
            if states is not None and 0 < k < len(actions):
                ms.set_state_dict(_state_at(states, names, k))
            # One StageGym step is `repeat` control steps of one action, but the file holds
            # one action per control step, so the import drives the adapter's control-step
            # hook directly (StageEnv.step would repeat a single action).
            base._sim_step(actions[min(k, len(actions) - 1)])
        last = min((t + 1) * repeat, len(actions)) - 1
        out_actions.append(group_actions.mean(axis=0))
        terms.append(bool(terminated[last]) if terminated is not None else False)
        truncs.append(bool(truncated[last]) if truncated is not None else False)
        observations.append(base.observe())
        sim_states.append(base.get_sim_state())
        flags = base.evaluate()
        stages.append(stage_reward(flags, base.stage_names))
        success = success or bool(flags["success"])
    if not (terms[-1] or truncs[-1]):
        truncs[-1] = True
    rewards = np.asarray(stages[1:], np.float32)
    if base.reward_mode == "success":
        rewards = (rewards == base.num_stages).astype(np.float32)
    keys = observations[0].keys()
    return Episode(
        observations={k: np.stack([o[k] for o in observations]) for k in keys},
        actions=np.clip(np.stack(out_actions), -1, 1).astype(np.float32),
        rewards=rewards,
        terminations=np.asarray(terms),
        truncations=np.asarray(truncs),
        seed=int(seed),
        success=success,
        max_stage=int(max(stages)),
        states=np.stack(sim_states),
        attrs={
            "final_success": bool(flags["success"]),
            "maniskill_episode_id": info["episode_id"],
            "maniskill_steps": len(actions),
        },
    )


def _nested(group: Any) -> dict[str, Any]:
    import h5py

    return {k: _nested(v) if isinstance(v, h5py.Group) else np.asarray(v) for k, v in group.items()}


def _state_names(where: str, states: dict[str, Any], ours: dict[str, Any]) -> dict[str, str]:
    """file entity -> our entity, per kind ("actors"/"articulations"). Names match except the
    robot, whose uid may differ (the motion planners use ``panda``, our tasks
    ``panda_wristcam``); an unmatched file entity maps to our single unmatched entity of the
    same state width."""
    mapping: dict[str, str] = {}
    for kind in ("actors", "articulations"):
        file_side, our_side = states.get(kind, {}), ours.get(kind, {})
        unmatched = [k for k in our_side if k not in file_side]
        for key, value in file_side.items():
            if key in our_side:
                mapping[f"{kind}/{key}"] = key
                continue
            width = value.shape[-1]
            same = [k for k in unmatched if our_side[k].shape[-1] == width]
            if len(same) != 1:
                raise DemoFormatError(
                    f"{where}: {kind[:-1]} {key!r} (state width {width}) has no counterpart in "
                    f"the StageGym env (its {kind}: {sorted(our_side)})"
                )
            mapping[f"{kind}/{key}"] = same[0]
            unmatched.remove(same[0])
    return mapping


def _state_at(states: dict[str, Any], names: dict[str, str], k: int) -> dict[str, Any]:
    import torch

    return {
        kind: {
            names[f"{kind}/{key}"]: torch.as_tensor(value[k : k + 1])
            for key, value in states.get(kind, {}).items()
        }
        for kind in ("actors", "articulations")
    }
