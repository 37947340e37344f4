"""Interoperability: import ManiSkill trajectory files, export to a local Minari dataset.

- :func:`import_maniskill` reads the ``.h5`` + ``.json`` pair that ManiSkill's motion
  planners and ``RecordEpisode`` write (``traj_<i>/{actions, env_states, ...}``, a JSON
  sidecar with ``env_info`` and per-episode seeds and control modes) and writes a StageGym demo
  file for the matching task. Observations, stage rewards and our ``states`` come from
  putting each recorded ManiSkill env state into our env; one StageGym step spans
  ``action_repeat`` ManiSkill steps.
- :func:`export_minari` writes a dataset into Minari's local store (``$MINARI_DATASETS_PATH``
  or ``~/.minari/datasets``) so that ``minari.load_dataset(id)`` reads it. Minari is optional:
  ``pip install 'stagegym[minari]'``. Minari's HDF5 storage encodes images as JPEG.
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from stagegym.demos.format import DemoFormatError, DemoNotFoundError
from stagegym.demos.loading import load

__all__ = ["export_minari", "import_maniskill"]


# ----------------------------------------------------------------------------- Minari
def export_minari(
    source: str | os.PathLike[str],
    dataset_id: str,
    *,
    description: str | None = None,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
) -> Any:
    """Export the demo file (or task id) ``source`` as the Minari dataset ``dataset_id``
    (e.g. ``"stagegym/ToyPickPlace/expert-v0"``); returns the ``MinariDataset``.

    Episodes keep their seeds, observations (a dict per key), actions, rewards, terminations
    and truncations; the env spec carries the recording kwargs, so
    ``dataset.recover_environment()`` makes the same env (after ``import stagegym``).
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

    ds = load(source)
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
        )
        for i, episode in enumerate(ds)
    ]
    with warnings.catch_warnings():
        # Minari recommends author/email/permalink for published datasets; a local export
        # need not have them, and the advice would repeat on every call.
        warnings.filterwarnings("ignore", message=r".* is set to None", category=UserWarning)
        return minari.create_dataset_from_buffers(
            dataset_id=dataset_id,
            buffer=buffers,
            env=spec,
            algorithm_name=ds.source,
            author=author,
            author_email=author_email,
            code_permalink=code_permalink,
            description=description
            or f"{len(ds)} StageGym demonstrations of {ds.env_id} from {ds.source}",
            observation_space=ds.observation_space,
            action_space=ds.action_space,
        )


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
