"""ManiSkill3 backend: contract, determinism, images, stages, state, vectorisation.

Budget (2 cores): one rgb env per task id (SAPIEN's renderer costs ~7 s per build), everything
else on headless state envs (``obs_mode="state"``: no camera, no renderer, ~1 s).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import stagegym  # noqa: F401  (registers the ids)
from stagegym.specs import TASKS

pytestmark = pytest.mark.maniskill

IDS = [i for i, s in TASKS.items() if s.backend == "maniskill"]
NAMES = [TASKS[i].name for i in IDS]

#: the object whose projection checks each task's images are upright
UPRIGHT_OBJECT = {
    "PegInsertion": "box",
    "PickPlace": "cube",
    "StackCube": "cubeA",
    "PokeCube": "cube",
    "LiftPegUpright": "peg",
    "HumanoidPlaceApple": "apple",
    "HumanoidTransportBox": "box",
}


def _project(sensor, point: np.ndarray) -> np.ndarray:
    """Pixel (row, col) of a world point in an OpenCV-convention camera (row 0 at the top)."""
    params = sensor.get_params()
    extrinsic = params["extrinsic_cv"][0].cpu().numpy()
    intrinsic = params["intrinsic_cv"][0].cpu().numpy()
    uvw = intrinsic @ (extrinsic @ np.append(point, 1.0))
    return np.array([uvw[1] / uvw[2], uvw[0] / uvw[2]])


@pytest.mark.parametrize("task_id", IDS, ids=NAMES)
def test_rgb_env(task_id: str) -> None:
    """check_env, deterministic first observation, info, stages, upright images."""
    spec = TASKS[task_id]
    env = gym.make(task_id, render_mode="rgb_array").unwrapped
    try:
        obs_a, info = env.reset(seed=7)
        obs_b, _ = env.reset(seed=7)
        for key in obs_a:
            assert obs_a[key].tobytes() == obs_b[key].tobytes(), f"{key} differs on reset(seed)"
        obs_c, _ = env.reset(seed=8)
        assert any(obs_a[k].tobytes() != obs_c[k].tobytes() for k in obs_a), "seed ignored"
        assert {"stage", "success", "max_stage", "stage_flags", "is_success"} <= set(info)
        assert list(info["stage_flags"]) == list(spec.stage_names)
        for cam in spec.cameras:
            image = obs_a[f"rgb_{cam}"]
            assert image.shape == (128, 128, 3) and image.dtype == np.uint8
            assert image.std() > 5, f"{cam} image is blank"
        # privileged data stays out of the observation
        assert set(obs_a) == {f"rgb_{c}" for c in spec.cameras} | {"proprio"} | (
            {"goal"} if env.has_goal else set()
        )
        env.action_space.seed(0)  # unseeded actions moved the hand camera differently each run
        for _ in range(3):
            _, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert 0 <= info["stage"] <= spec.num_stages == 3
            assert reward == info["stage"] and not terminated and not truncated

        # upright: the object's pixels sit where the camera model projects its centre
        from mani_skill.utils.structs.pose import Pose

        ms = env.maniskill_env
        obj = getattr(ms, UPRIGHT_OBJECT[spec.name])
        centre = obj.pose.p[0].cpu().numpy()
        shown = env._sim_render_cameras()
        pose = obj.pose
        obj.set_pose(Pose.create_from_pq(p=[10.0, 10.0, -10.0]))  # out of every view
        hidden = env._sim_render_cameras()
        obj.set_pose(pose)
        checked = 0
        for cam in spec.cameras:
            mask = np.abs(shown[cam].astype(int) - hidden[cam].astype(int)).sum(-1) > 30
            if mask.sum() < 10:
                continue  # not in this camera's view
            expected = _project(ms.scene.sensors[f"{cam}_camera"], centre)
            if not np.all((expected > 10) & (expected < 117)):
                continue  # centre out of view: the visible part's centroid says little
            rows, cols = np.nonzero(mask)
            seen = np.array([rows.mean(), cols.mean()])
            flipped = np.array([127 - expected[0], 127 - expected[1]])
            assert np.linalg.norm(seen - expected) < 14, (cam, seen, expected)
            if np.linalg.norm(expected - flipped) > 30:
                assert np.linalg.norm(seen - expected) < np.linalg.norm(seen - flipped)
            checked += 1
        assert checked >= 1, f"{UPRIGHT_OBJECT[spec.name]} not visible in any camera"

        frame = env.render()  # the front view
        assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8 and frame.std() > 5

        check_env(env, skip_render_check=True)  # last: it closes the env
    finally:
        env.close()


# ----------------------------------------------------------------------------- state envs
_STATE_ENVS: dict[str, gym.Env] = {}


@pytest.fixture(scope="module")
def state_env():
    def get(task_id: str) -> gym.Env:
        if task_id not in _STATE_ENVS:
            _STATE_ENVS[task_id] = gym.make(task_id, obs_mode="state")
        return _STATE_ENVS[task_id]

    yield get
    for env in _STATE_ENVS.values():
        env.close()
    _STATE_ENVS.clear()


@pytest.mark.parametrize("task_id", IDS, ids=NAMES)
def test_state_env_is_headless(task_id: str, state_env) -> None:
    env = state_env(task_id)
    ms = env.unwrapped.maniskill_env
    assert not ms.scene.can_render() and ms.backend.render_device is None  # no renderer at all
    assert ms.scene.sensors == {} and env.unwrapped.cameras == ()  # no camera sensor either
    obs, _ = env.reset(seed=0)
    expected = {"proprio", "state"} | ({"goal"} if env.unwrapped.has_goal else set())
    assert set(obs) == expected
    robot = ms.agent.robot
    dof = robot.get_qpos().shape[-1]
    hands = 2 if TASKS[task_id].action_dim == 25 else 1
    assert obs["proprio"].shape == (2 * dof + 7 * hands,)
    np.testing.assert_allclose(obs["proprio"][:dof], robot.get_qpos()[0].numpy(), atol=1e-6)
    assert obs["state"].shape[0] > obs["proprio"].shape[0]


def test_pickplace_goal_is_hidden_and_observed(state_env) -> None:
    env = state_env("StageGym/PickPlace-v0")
    obs, _ = env.reset(seed=3)
    ms = env.unwrapped.maniskill_env
    np.testing.assert_allclose(obs["goal"], ms.goal_site.pose.p[0].numpy(), atol=1e-6)
    assert ms.goal_site in ms._hidden_objects


def test_sim_state_roundtrip(state_env) -> None:
    env = state_env("StageGym/StackCube-v0")
    env.reset(seed=1)
    raw = env.unwrapped
    for _ in range(5):
        env.step(env.action_space.sample())
    state = raw.get_sim_state()
    assert state.dtype == np.float64 and state.ndim == 1
    saved = raw.observe()
    for _ in range(5):
        env.step(env.action_space.sample())
    raw.set_sim_state(state)
    restored = raw.observe()
    for key in saved:
        np.testing.assert_allclose(restored[key], saved[key], atol=1e-5, err_msg=key)
    np.testing.assert_allclose(raw.get_sim_state(), state, atol=1e-6)


def test_horizon_not_maniskill_time_limit(state_env) -> None:
    env = state_env("StageGym/PokeCube-v0")  # ManiSkill's own limit is 50 control steps
    env.reset(seed=0)
    ms = env.unwrapped.maniskill_env
    zero = np.zeros(7, np.float32)
    for t in range(1, 101):
        *_, terminated, truncated, _ = env.step(zero)
        assert truncated == (t == 100) and not terminated
    assert int(ms.elapsed_steps[0]) == 200  # no ManiSkill auto-reset or truncation on the way


def test_dense_reward_is_maniskill_normalized() -> None:
    env = gym.make("StageGym/PickPlace-v0", obs_mode="state", cameras=(), reward_mode="dense")
    try:
        env.reset(seed=0)
        ms = env.unwrapped.maniskill_env
        _, reward, *_ = env.step(np.zeros(7, np.float32))
        expected = ms.compute_normalized_dense_reward(obs=None, action=None, info=ms.get_info())
        assert 0.0 <= reward <= 1.0 and reward == pytest.approx(float(expected[0]), abs=1e-6)
    finally:
        env.close()


def test_num_envs_needs_cuda() -> None:
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA; see test_gpu_batched")
    with pytest.raises(ValueError, match="needs a CUDA device"):
        gym.make("StageGym/PickPlace-v0", num_envs=4)
    with pytest.raises(ValueError, match="physx_cuda"):
        gym.make("StageGym/PickPlace-v0", num_envs=4, sim_backend="physx_cpu")


def test_reset_masks_grasp_per_env() -> None:
    """The post-reset grasp mask covers exactly the envs a (partial) reset touched."""
    import torch

    from stagegym.envs.maniskill import _reset_env_mask

    assert _reset_env_mask(3, {}).tolist() == [True, True, True]
    assert _reset_env_mask(4, {"env_idx": torch.tensor([1, 3])}).tolist() == [
        False,
        True,
        False,
        True,
    ]


@pytest.mark.gpu
def test_gpu_batched() -> None:
    import torch

    if not torch.cuda.is_available():
        pytest.skip("needs CUDA")
    env = gym.make("StageGym/PickPlace-v0", num_envs=4, obs_mode="state", cameras=()).unwrapped
    obs, info = env.reset(seed=0)
    assert obs["proprio"].shape == (4, 25) and info["stage"].shape == (4,)
    _, reward, _, truncated, info = env.step(np.zeros((4, 7), np.float32))
    assert reward.shape == (4,) and truncated.shape == (4,)
    env.close()


# ----------------------------------------------------------------------------- stages
_EXPERT_TASKS = [
    "PegInsertion",
    "PickPlace",
    "StackCube",
    "PokeCube",
    "LiftPegUpright",
    "HumanoidPlaceApple",
    "HumanoidTransportBox",
]
#: seed 0 is one of the 6 of 50 seeds on which the TransportBox expert drops the box
_EXPERT_SEED = {"HumanoidTransportBox": 1}


@pytest.mark.parametrize("name", _EXPERT_TASKS)
def test_expert_reaches_every_stage(name: str, state_env) -> None:
    """The shipped motion planners (converted to ee-delta control), our PokeCube expert and
    the scripted G1 experts (a real grasp: ManiSkill's ``is_grasped`` / ``box_grasped``)."""
    from stagegym.experts import get_expert

    task_id = f"StageGym/{name}-v0"
    expert = get_expert(task_id)
    env = state_env(task_id)
    obs, info = env.reset(seed=_EXPERT_SEED.get(name, 0))
    expert.reset(env.unwrapped)
    seen = {k for k, v in info["stage_flags"].items() if v}
    for _ in range(100):
        obs, *_, info = env.step(expert.act(env.unwrapped, obs))
        seen |= {k for k, v in info["stage_flags"].items() if v}
    assert seen == set(TASKS[task_id].stage_names)
    assert info["success"] and info["max_stage"] == 3 and info["stage"] == 3
    # the next episode starts empty-handed: no grasp read from the last episode's contacts
    _, info = env.reset(seed=1)
    assert info["stage"] == 0 and not any(info["stage_flags"].values()), info["stage_flags"]


def test_pickplace_stage_progress_nears_zero_through_the_expert_s_stages(state_env) -> None:
    from stagegym.experts import get_expert

    task_id = "StageGym/PickPlace-v0"
    expert, env = get_expert(task_id), state_env(task_id)
    obs, info = env.reset(seed=0)
    expert.reset(env.unwrapped)
    by_stage = {0: [env.unwrapped.stage_progress()]}
    for _ in range(100):
        obs, *_, info = env.step(expert.act(env.unwrapped, obs))
        by_stage.setdefault(info["stage"], []).append(env.unwrapped.stage_progress())
    assert {0, 1, 3} <= set(by_stage)  # the expert may place and stop in one step
    for stage in set(by_stage) - {3}:  # each stage ends nearer its next one than it began
        assert by_stage[stage][-1] > by_stage[stage][0], (stage, by_stage[stage])
    assert set(by_stage[3]) == {0.0}


def _set_pose(actor, p, q=(1.0, 0.0, 0.0, 0.0)) -> None:
    import sapien

    actor.set_pose(sapien.Pose(p, q))
    actor.set_linear_velocity(np.zeros(3))
    actor.set_angular_velocity(np.zeros(3))


def test_place_apple_stages_by_pose(state_env) -> None:
    env = state_env("StageGym/HumanoidPlaceApple-v0")
    env.reset(seed=0)
    raw, zero = env.unwrapped, np.zeros(25, np.float32)
    ms = raw.maniskill_env
    bowl = ms.bowl.pose.p[0].numpy()
    _set_pose(ms.apple, bowl + np.array([0.0, 0.0, 0.15]))
    flags = raw.evaluate()
    assert flags["apple_above_bowl"] and not flags["success"]
    raise_right_arm = np.zeros(25, np.float32)
    raise_right_arm[2] = -1.0  # right shoulder pitch: the hand must end > 0.125 m above the bowl
    for _ in range(3):
        env.step(raise_right_arm)
    _set_pose(ms.apple, bowl + np.array([0.0, 0.0, 0.03]))  # dropped into the bowl
    for _ in range(5):
        *_, info = env.step(zero)
    assert info["success"] and info["stage"] == 3


def test_transport_box_stages_by_pose(state_env) -> None:
    env = state_env("StageGym/HumanoidTransportBox-v0")
    env.reset(seed=0)
    raw, zero = env.unwrapped, np.zeros(25, np.float32)
    ms = raw.maniskill_env
    q = ms.box.pose.q[0].numpy()
    _set_pose(ms.box, [0.0, 0.66, 0.95], q)  # over the destination table
    flags = raw.evaluate()
    assert flags["box_above_table2"] and not flags["success"]
    _set_pose(ms.box, [0.0, 0.66, 0.7508], q)  # resting on it, not held
    for _ in range(5):
        *_, info = env.step(zero)
    assert info["success"] and info["stage"] == 3


# ----------------------------------------------------------------------------- processes
def _run(code: str, env: dict[str, str] | None = None, timeout: int = 240):
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )


def test_make_vec_async_and_no_asset_download(tmp_path) -> None:
    """Fresh process: all 7 ids made headless, rgb async workers, fork guard; no asset folder."""
    asset_dir = tmp_path / "ms_assets"
    code = """
        import gymnasium as gym, numpy as np, stagegym
        from stagegym.specs import TASKS
        for tid in [i for i, s in TASKS.items() if s.backend == "maniskill"]:
            env = gym.make(tid, obs_mode="state", cameras=())
            env.reset(seed=0)
            env.close()
        envs = gym.make_vec("StageGym/PickPlace-v0", num_envs=2, vectorization_mode="async",
                            cameras=("base",))
        obs, info = envs.reset(seed=[0, 1])
        assert obs["rgb_base"].shape == (2, 128, 128, 3), obs["rgb_base"].shape
        assert not np.array_equal(obs["proprio"][0], obs["proprio"][1])
        obs, r, te, tr, info = envs.step(np.zeros((2, 7), np.float32))
        assert r.shape == (2,) and info["stage"].shape == (2,)
        envs.close()
        # once this process has rendered, fork children get a clear error instead of a hang
        gym.make("StageGym/PickPlace-v0", cameras=("base",)).reset(seed=0)
        envs = gym.make_vec("StageGym/PickPlace-v0", num_envs=2, vectorization_mode="async",
                            cameras=("base",))
        try:
            envs.reset(seed=0)
        except Exception as exc:
            assert "forked" in str(exc) and "spawn" in str(exc), exc
        else:
            raise AssertionError("no RendererForkError")
        envs.close(terminate=True)
        print("OK")
    """
    result = _run(code, {"MS_ASSET_DIR": str(asset_dir)})
    assert result.returncode == 0 and "OK" in result.stdout, result.stderr[-3000:]
    assert not asset_dir.exists(), "ManiSkill created its asset folder"


def test_missing_vulkan_has_clear_error(tmp_path) -> None:
    code = """
        import gymnasium as gym, stagegym
        from stagegym.envs.maniskill import VulkanUnavailableError
        try:
            gym.make("StageGym/PickPlace-v0").reset(seed=0)
        except VulkanUnavailableError as exc:
            print("CLEAR", exc)
    """
    result = _run(code, {"VK_ICD_FILENAMES": str(tmp_path / "missing_icd.json")})
    assert "CLEAR" in result.stdout, (result.stdout[-2000:], result.stderr[-2000:])
    assert "system-deps.sh" in result.stdout and "libvulkan1" in result.stdout
