"""Gymnasium-Robotics backend (FetchPickAndPlace, FrankaKitchen): contract details, seeds,
stages reachable in order by the experts, FrankaKitchen's shipped demos, upright images, fast
render settings that survive resets, several envs per process, exact state restore."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from stagegym.specs import TASKS

pytestmark = pytest.mark.robotics

FETCH = "StageGym/FetchPickAndPlace-v0"
KITCHEN = "StageGym/FrankaKitchen-v0"
_IDS = [FETCH, KITCHEN]


@pytest.fixture(scope="module")
def envs():
    made = {i: gym.make(i, obs_mode="state") for i in _IDS}
    yield made
    for env in made.values():
        env.close()


def _rollout(env, seed, steps=None):
    from stagegym.experts import get_expert

    expert = get_expert(env.spec.id)
    obs, info = env.reset(seed=seed)
    expert.reset(env.unwrapped)
    infos = [info]
    for _ in range(steps or env.unwrapped.horizon):
        obs, reward, terminated, truncated, info = env.step(expert.act(env.unwrapped, obs))
        assert reward == info["stage"] and not terminated
        infos.append(info)
    assert truncated == (steps is None)
    return infos


@pytest.mark.parametrize("task_id", _IDS)
def test_check_env_spaces_and_seeds(envs, task_id):
    env = envs[task_id]
    check_env(env.unwrapped, skip_render_check=True)
    dims = {FETCH: (10, 28), KITCHEN: (18, 59)}[task_id]
    assert env.observation_space["proprio"].shape == (dims[0],)
    assert env.observation_space["state"].shape == (dims[1],)
    keys = {"proprio", "state", "goal"} if task_id == FETCH else {"proprio", "state"}
    assert set(env.observation_space.spaces) == keys
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=6)
    c, _ = env.reset(seed=5)
    for key in a:
        assert a[key].tobytes() == c[key].tobytes()
    assert a["state"].tobytes() != b["state"].tobytes()
    assert env.unwrapped.horizon == TASKS[task_id].horizon
    with pytest.raises(TypeError, match=r"render_qualty.*render_quality"):
        gym.make(task_id, render_qualty="fast")


def test_fetch_goal_key_is_the_goal_and_proprio_is_robot_only(envs):
    env = envs[FETCH]
    obs, _ = env.reset(seed=3)
    raw = env.unwrapped
    np.testing.assert_allclose(obs["goal"], raw.goal, rtol=1e-6)
    np.testing.assert_allclose(obs["proprio"][:3], obs["state"][:3])  # gripper position
    block = raw.object_position
    assert not any(np.allclose(obs["proprio"][i : i + 3], block) for i in range(8))


def test_fetch_expert_reaches_every_stage_in_order(envs):
    env = envs[FETCH]
    # a goal in the air: the three stages come one after another
    seed = next(s for s in range(50) if env.reset(seed=s)[0]["goal"][2] > 0.6)
    infos = _rollout(env, seed)
    first = {
        name: next(t for t, i in enumerate(infos) if i["stage_flags"][name])
        for name in TASKS[FETCH].stage_names
    }
    assert 0 < first["object_grasped"] < first["object_lifted"] < first["success"]
    assert [infos[t]["stage"] for t in first.values()] == [1, 2, 3]
    assert infos[-1]["success"] and infos[-1]["max_stage"] == 3


def test_fetch_lift_flag_and_dense_reward(envs):
    env = gym.make(FETCH, obs_mode="state", cameras=(), reward_mode="dense")
    try:
        env.reset(seed=0)
        _, reward, *_, info = env.step(np.zeros(4, np.float32))
        raw = env.unwrapped
        assert reward == pytest.approx(-np.linalg.norm(raw.object_position - raw.goal))
        assert not info["stage_flags"]["object_lifted"]  # resting on the table
    finally:
        env.close()


def test_kitchen_stages_are_prefixes_of_the_subtask_order(envs):
    env = envs[KITCHEN]
    env.reset(seed=0)
    raw = env.unwrapped
    data = raw.data
    # open the slide cabinet only: complete by FrankaKitchen's test, yet stage 0
    state = raw.get_sim_state()
    data.qpos[19] = 0.37
    raw.set_sim_state(raw.get_sim_state())
    assert raw.completed_subtasks == ["slide cabinet"]
    assert raw.evaluate() == dict.fromkeys(TASKS[KITCHEN].stage_names, False)
    data.qpos[22] = -0.75  # and the microwave: stage 1
    raw.set_sim_state(raw.get_sim_state())
    flags = raw.evaluate()
    assert flags["microwave_open"] and not flags["kettle_moved"]
    raw.set_sim_state(state)
    assert raw.completed_subtasks == []


def test_kitchen_expert_reaches_every_stage_in_order_and_keeps_them(envs):
    env = envs[KITCHEN]
    infos = _rollout(env, seed=0)
    first = {
        name: next(t for t, i in enumerate(infos) if i["stage_flags"][name])
        for name in TASKS[KITCHEN].stage_names
    }
    stages = list(first.values())
    assert stages[0] > 0 and stages == sorted(set(stages)), first  # one after another
    assert [infos[t]["stage"] for t in stages] == [1, 2, 3, 4]
    # the test is on the current state: nothing undone by the later subtasks
    assert infos[-1]["success"] and infos[-1]["stage"] == infos[-1]["max_stage"] == 4
    from stagegym.envs.robotics import KITCHEN_TASKS

    assert env.unwrapped.completed_subtasks == list(KITCHEN_TASKS)


def test_kitchen_ships_ten_demos_that_load_validate_and_replay():
    """Beyond the paper: 10 compact episodes (ship_count's default); two replayed, as for
    the paper's tasks (``stagegym demos verify FrankaKitchen`` replays all ten)."""
    from stagegym.demos import load
    from stagegym.demos.generate import ship_count, verify_shipped
    from stagegym.demos.manifest import read_manifest

    result = verify_shipped(KITCHEN, episodes=2)
    assert result.ok and result.episodes == ship_count(KITCHEN) == 10
    assert result.successful == result.episodes
    assert result.reproduced == result.replayed == 2
    entry = read_manifest()["datasets"][KITCHEN]
    assert entry["count"] == 10 and entry["replay_reproduces"] == "10/10"
    assert entry["expert"] == "robotics-scripted"
    with load(KITCHEN, obs_mode="state", cameras=()) as ds:  # compact: rendered from states
        episode = ds[0]
        assert episode.num_samples <= TASKS[KITCHEN].horizon
        assert episode.observations["proprio"].shape == (episode.num_samples + 1, 18)


@pytest.mark.parametrize("task_id", _IDS)
def test_sim_state_restores_exactly(envs, task_id):
    env = envs[task_id]
    raw = env.unwrapped
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (10, env.action_space.shape[0])).astype(np.float32)
    env.reset(seed=1)
    for a in actions[:4]:
        env.step(a)
    saved = raw.get_sim_state()
    first = [env.step(a)[0] for a in actions[4:]]
    env.reset(seed=99)
    raw.set_sim_state(saved)
    second = [env.step(a)[0] for a in actions[4:]]
    for x, y in zip(first, second, strict=True):
        for key in x:
            assert x[key].tobytes() == y[key].tobytes(), key
    with pytest.raises(ValueError, match="shape"):
        raw.set_sim_state(saved[:-1])


# ----------------------------------------------------------------------------- images
def _project(point, cam_pos, forward, up, fovy, size):
    """(row, col) of a world point in an upright image from a camera at ``cam_pos``."""
    right = np.cross(forward, up)
    p = point - cam_pos
    depth = p @ forward
    focal = 0.5 * size / np.tan(np.deg2rad(fovy) / 2)
    return np.array([size / 2 - focal * (p @ up) / depth, size / 2 + focal * (p @ right) / depth])


def _paint(model, geoms):
    for g in geoms:
        model.geom_matid[g] = -1
        model.geom_rgba[g] = (1, 0, 1, 1)


def _magenta_centre(img):
    r, g, b = (img[..., i].astype(int) for i in range(3))
    mask = (r > 120) & (b > 120) & (g < 0.5 * np.minimum(r, b))
    assert mask.sum() > 5, "painted object not visible"
    return np.argwhere(mask).mean(axis=0)


def _check_upright(img, point, frame, fovy):
    size = img.shape[0]
    expected = _project(point, *frame, fovy, size)
    above = _project(point + np.array([0, 0, 0.1]), *frame, fovy, size)
    assert above[0] < expected[0] - 3  # up is up in the projection
    seen = _magenta_centre(img)
    assert np.linalg.norm(seen - expected) < 0.05 * size, (seen, expected)
    for wrong in ([size - 1 - expected[0], expected[1]], [expected[0], size - 1 - expected[1]]):
        assert np.linalg.norm(seen - np.array(wrong)) > 0.1 * size


def test_fetch_front_is_upright():
    env = gym.make(FETCH)
    try:
        raw = env.unwrapped
        env.reset(seed=2)
        model, data = raw.model, raw.data
        _paint(model, raw._object)
        obs = raw.observe()
        cam = model.camera("external_camera_0").id
        frame = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x, y, z
        view = (data.cam_xpos[cam], -frame[:, 2], frame[:, 1])
        _check_upright(obs["rgb_front"], raw.object_position, view, model.cam_fovy[cam])
        assert obs["goal"].shape == (3,)
    finally:
        env.close()


def test_kitchen_front_is_upright():
    env = gym.make(KITCHEN)
    try:
        raw = env.unwrapped
        env.reset(seed=0)
        model, data = raw.model, raw.data
        from stagegym.envs.robotics import _subtree_geoms

        _paint(model, _subtree_geoms(model, "kettle"))
        # off the image's centre lines, so that a mirrored image would be caught
        data.qpos[23:25] += (0.25, 0.1)
        raw.set_sim_state(raw.get_sim_state())
        obs = raw.observe()
        frame = raw._renderer.camera_frame()
        point = data.body("kettle").xpos + np.array([0, 0, 0.08])  # the kettle's middle
        _check_upright(obs["rgb_front"], point, frame, model.vis.global_.fovy)
    finally:
        env.close()


@pytest.mark.parametrize("task_id", _IDS)
def test_fast_settings_survive_resets_and_default_restores(task_id):
    import mujoco

    fast = gym.make(task_id)
    default = gym.make(task_id, render_quality="default")
    try:
        first = fast.reset(seed=4)[0]["rgb_front"]
        for seed in (5, 6):
            fast.reset(seed=seed)
        assert fast.reset(seed=4)[0]["rgb_front"].tobytes() == first.tobytes()
        renderer = fast.unwrapped._renderer
        flags = renderer._scene.flags
        assert renderer.model.vis.quality.offsamples == 0
        assert flags[mujoco.mjtRndFlag.mjRND_SHADOW] == 0
        sim = fast.unwrapped.sim_env
        theirs = getattr(sim, "robot_env", sim).mujoco_renderer
        assert theirs._viewers == {}  # gymnasium's renderer never made a context
        reference = default.reset(seed=4)[0]["rgb_front"]
        assert default.unwrapped._renderer._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] == 1
        diff = np.abs(reference.astype(int) - first.astype(int)).mean()
        assert 0 < diff < 30
    finally:
        fast.close()
        default.close()


def test_two_envs_in_one_process_each_render_their_own_scene():
    a = gym.make(FETCH, render_mode="rgb_array")
    b = gym.make(KITCHEN)
    try:
        a0 = a.reset(seed=7)[0]["rgb_front"]
        b0 = b.reset(seed=3)[0]["rgb_front"]
        for _ in range(2):
            a.step(a.action_space.sample())
            b.step(b.action_space.sample())
        assert a.reset(seed=7)[0]["rgb_front"].tobytes() == a0.tobytes()
        assert b.reset(seed=3)[0]["rgb_front"].tobytes() == b0.tobytes()
        assert np.array_equal(a.render(), a0)
        b.close()
        frame = a.step(np.zeros(4, np.float32))[0]["rgb_front"]
        assert frame.std() > 20  # a real scene, not a black frame
    finally:
        a.close()
