"""MuJoCo rendering shared by Meta-World and robosuite: upright images (checked against the
camera's projection of a known point), fast settings that survive resets, the default
quality switch, several envs in one process, and the MUJOCO_GL choice."""

from __future__ import annotations

import gc

import gymnasium as gym
import numpy as np
import pytest

from stagegym.envs import _mujoco
from stagegym.specs import TASKS

_MW = "StageGym/MetaWorldPegInsertSide-v0"
_RS = "StageGym/RobosuiteLift-v0"


def _project(model, data, camera: str, point: np.ndarray, size: int) -> np.ndarray:
    """(row, col) of a world point in the upright image of ``camera``.

    MuJoCo cameras look along their -z axis with +y up the image. A camera whose +y points
    down in the world (Meta-World's corner cameras) sees the scene upside down; its upright
    image is that view turned 180 degrees."""
    cam = model.camera(camera).id
    frame = data.cam_xmat[cam].reshape(3, 3)  # columns: the camera's x, y, z axes in world
    p = frame.T @ (point - data.cam_xpos[cam])
    focal = 0.5 * size / np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)
    pixel = np.array([size / 2 - focal * p[1] / -p[2], size / 2 + focal * p[0] / -p[2]])
    if frame[2, 1] < 0:  # mounted upside down
        pixel = size - pixel
    return pixel


def _paint(model, body: str) -> None:
    """Paint a body's geoms pure magenta (no material) so its pixels can be found."""
    root = model.body(body).id
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == root:
            model.geom_matid[g] = -1
            model.geom_rgba[g] = (1, 0, 1, 1)


def _magenta_centre(img: np.ndarray) -> np.ndarray:
    r, g, b = (img[..., i].astype(int) for i in range(3))
    mask = (r > 120) & (b > 120) & (g < 0.5 * np.minimum(r, b))
    assert mask.sum() > 10, "painted object not visible"
    return np.argwhere(mask).mean(axis=0)


def _check_upright(img, model, data, camera, point):
    size = img.shape[0]
    expected = _project(model, data, camera, point, size)
    above = _project(model, data, camera, point + np.array([0, 0, 0.1]), size)
    assert above[0] < expected[0] - 5  # the projection itself is upright: up is up
    seen = _magenta_centre(img)
    assert np.linalg.norm(seen - expected) < 0.04 * size, (seen, expected)
    # the test can tell: a flipped or mirrored image would put the object elsewhere
    for wrong in ([size - 1 - expected[0], expected[1]], [expected[0], size - 1 - expected[1]]):
        assert np.linalg.norm(seen - np.array(wrong)) > 0.1 * size


@pytest.mark.metaworld
def test_metaworld_front_is_upright():
    env = gym.make(_MW)
    try:
        raw = env.unwrapped
        env.reset(seed=0)
        _paint(raw.sim_env.model, "peg")
        obs = raw.observe()
        peg = raw.sim_env.data.body("peg").xpos
        mw = raw.sim_env
        assert mw.data.cam_xmat[mw.model.camera("corner4").id].reshape(3, 3)[2, 1] < 0
        _check_upright(obs["rgb_front"], mw.model, mw.data, "corner4", peg)
    finally:
        env.close()


@pytest.mark.robosuite
def test_robosuite_cameras_are_upright():
    env = gym.make(_RS)
    try:
        raw = env.unwrapped
        env.reset(seed=0)
        sim = raw.sim_env.sim
        model, data = sim.model._model, sim.data._data
        cube = raw.sim_env.cube.root_body
        _paint(model, cube)
        # off the image's centre lines, so that a mirrored image would be caught
        pose = sim.data.get_joint_qpos(raw.sim_env.cube.joints[0]).copy()
        pose[:2] += (0.06, 0.08)
        sim.data.set_joint_qpos(raw.sim_env.cube.joints[0], pose)
        sim.forward()
        obs = raw.observe()
        point = data.body(cube).xpos
        _check_upright(obs["rgb_agentview"], model, data, "agentview", point)
        _check_upright(obs["rgb_eye_in_hand"], model, data, "robot0_eye_in_hand", point)
    finally:
        env.close()


@pytest.mark.metaworld
def test_metaworld_goals_are_in_view():
    """No ``goal`` key: every task's goal marker projects into the front image."""
    for spec in TASKS.values():
        if spec.backend != "metaworld":
            continue
        env = gym.make(spec.id, obs_mode="state", cameras=())
        try:
            for seed in range(5):
                env.reset(seed=seed)
                mw = env.unwrapped.sim_env
                row, col = _project(mw.model, mw.data, "corner4", mw._target_pos, 224)
                assert 0 <= row < 224 and 0 <= col < 224, (spec.id, seed, row, col)
        finally:
            env.close()


def _scene_flags(renderer) -> tuple[int, int]:
    import mujoco

    flags = renderer._scene.flags
    return int(flags[mujoco.mjtRndFlag.mjRND_SHADOW]), int(
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION]
    )


@pytest.mark.metaworld
@pytest.mark.robosuite
@pytest.mark.parametrize("task_id", [_MW, _RS])
def test_fast_settings_survive_resets_and_default_restores(task_id):
    fast = gym.make(task_id)
    default = gym.make(task_id, render_quality="default")
    try:
        first = fast.reset(seed=4)[0]
        for seed in (5, 6, 7):
            fast.reset(seed=seed)
        again = fast.reset(seed=4)[0]
        key = f"rgb_{TASKS[task_id].cameras[0]}"
        assert first[key].tobytes() == again[key].tobytes()
        renderer = fast.unwrapped._renderer
        assert renderer.model.vis.quality.offsamples == 0 and _scene_flags(renderer) == (0, 0)
        if task_id == _RS:  # robosuite never builds its own render context
            assert fast.unwrapped.sim_env.sim._render_context_offscreen is None

        reference = default.reset(seed=4)[0][key]
        renderer = default.unwrapped._renderer
        assert renderer.model.vis.quality.offsamples > 0 and _scene_flags(renderer) == (1, 1)
        diff = np.abs(reference.astype(int) - first[key].astype(int)).mean()
        assert 0 < diff < 25  # the same scene, drawn with shadows, reflections and MSAA
    finally:
        fast.close()
        default.close()


@pytest.mark.metaworld
@pytest.mark.robosuite
def test_two_tasks_in_one_process_each_render_their_own_scene():
    a = gym.make(_MW, render_mode="rgb_array")
    try:
        a0 = a.reset(seed=7)[0]["rgb_front"]
        b = gym.make(_RS)
        b0 = b.reset(seed=3)[0]
        for _ in range(3):
            a.step(a.action_space.sample())
            b.step(b.action_space.sample())
        assert a.reset(seed=7)[0]["rgb_front"].tobytes() == a0.tobytes()
        assert b.reset(seed=3)[0]["rgb_agentview"].tobytes() == b0["rgb_agentview"].tobytes()
        assert np.array_equal(a.render(), a0)
        b.close()
        del b
        gc.collect()
        assert a.reset(seed=7)[0]["rgb_front"].tobytes() == a0.tobytes()
        frame = a.step(np.zeros(4, np.float32))[0]["rgb_front"]
        assert frame.mean() > 40 and frame.std() > 20  # a real scene, not a black frame
    finally:
        a.close()


@pytest.mark.metaworld
@pytest.mark.robosuite
def test_state_only_envs_never_render(monkeypatch):
    monkeypatch.setattr(_mujoco, "ensure_mujoco_gl", lambda: pytest.fail("chose MUJOCO_GL"))
    for task_id, kwargs in ((_MW, {}), (_RS, {"cameras": ()})):
        env = gym.make(task_id, obs_mode="state", **kwargs)
        try:
            env.reset(seed=0)
            assert env.unwrapped._renderer is None
            assert not any(k.startswith("rgb_") for k in env.step(env.action_space.sample())[0])
        finally:
            env.close()


def test_mujoco_gl_user_choice_is_kept(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(_mujoco, "_probe", lambda backend: pytest.fail("probed"))
    assert _mujoco.ensure_mujoco_gl() == "osmesa"


def test_mujoco_gl_falls_back_then_fails_clearly(monkeypatch):
    for name in ("MUJOCO_GL", "PYOPENGL_PLATFORM"):
        monkeypatch.setenv(name, "placeholder")  # so that undo restores the real value,
        monkeypatch.delenv(name)  # including "unset", after ensure_mujoco_gl wrote to it
    monkeypatch.setattr(_mujoco, "_probe", lambda b: None if b == "osmesa" else "no EGL")
    assert _mujoco.ensure_mujoco_gl() == "osmesa"
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.setattr(_mujoco, "_probe", lambda b: f"no {b}")
    with pytest.raises(_mujoco.MujocoGLError, match=r"libegl1.*libosmesa6"):
        _mujoco.ensure_mujoco_gl()


@pytest.mark.metaworld
def test_a_headless_backend_works_here():
    assert any(_mujoco._probe(backend) is None for backend in _mujoco.GL_BACKENDS)


_ASYNC_SCRIPT = """
import gymnasium as gym, stagegym
envs = gym.make_vec("%s", num_envs=2, vectorization_mode="async")
obs, _ = envs.reset(seed=0)
obs, *_ = envs.step(envs.action_space.sample())
assert obs["rgb_front"].shape == (2, 224, 224, 3), obs["rgb_front"].shape
assert (obs["rgb_front"].reshape(2, -1).std(axis=1) > 20).all()
envs.close()
print("ok")
"""


@pytest.mark.metaworld
def test_async_vector_env_renders_in_its_workers():
    """AsyncVectorEnv makes a throwaway env in the parent before forking its workers; the
    renderer is made at the first frame, so no EGL state is inherited by the workers.
    Run in a fresh process: a process that has rendered already cannot fork renderers."""
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", _ASYNC_SCRIPT % _MW], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0 and "ok" in done.stdout, done.stderr[-2000:]


_FORK_AFTER_RENDER_SCRIPT = """
import gymnasium as gym, stagegym
env = gym.make("%s")
env.reset(seed=0)
env.step(env.action_space.sample())
envs = gym.make_vec("%s", num_envs=2, vectorization_mode="async")
try:
    envs.reset(seed=0)
except Exception as exc:
    print(type(exc).__name__, exc)
else:
    raise SystemExit("the fork children rendered")
envs.close(terminate=True)
envs = gym.make_vec("%s", num_envs=2, vectorization_mode="async",
                    vector_kwargs={"context": "spawn"})
obs, _ = envs.reset(seed=0)
assert obs["rgb_front"].shape[0] == 2
envs.close()
print("spawn ok")
"""


@pytest.mark.metaworld
def test_fork_after_rendering_raises_a_clear_error_not_a_hang():
    """A process that rendered and then forks async workers: their first frame would wait
    forever on the inherited GL state; the workers raise RendererForkError naming 'spawn',
    and the spawn context then works."""
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", _FORK_AFTER_RENDER_SCRIPT % (_MW, _MW, _MW)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "RendererForkError" in done.stdout and "'spawn'" in done.stdout, done.stdout
    assert "spawn ok" in done.stdout, done.stdout


_CULL_XML = """<mujoco><asset>
  <mesh name="rod" vertex="0.6 -.02 -.02  3 -.02 -.02  0.6 .02 -.02  3 .02 -.02
                           0.6 -.02 .02  3 -.02 .02  0.6 .02 .02  3 .02 .02"/>
</asset><worldbody><light pos="0 -1 3" dir="0 0.3 -1"/>
  <camera name="front" pos="0 -2 0.5" xyaxes="1 0 0 0 0 1" fovy="45"/>
  <geom name="floor" type="plane" size="5 5 .1" rgba="0 0 1 1"/>
  <geom name="seen" type="sphere" pos="0 0 0.5" size=".15" rgba="1 0 0 1"/>
  <geom name="behind" type="sphere" pos="0 -3 0.5" size=".3" rgba="0 1 0 1"/>
  <geom name="aside" type="capsule" pos="3 0 0.5" size=".1 .3" rgba="1 1 0 1"/>
  <geom name="rod" type="mesh" mesh="rod" pos="0 0 0.5" rgba="1 0 1 1"/>
</worldbody></mujoco>"""


@pytest.mark.metaworld  # needs mujoco, as the Meta-World extra brings it
def test_view_culling_drops_only_what_the_camera_cannot_see():
    import mujoco

    model = mujoco.MjModel.from_xml_string(_CULL_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = _mujoco.CameraRenderer(model, data, 64, 64)
    try:
        assert renderer.cull
        culled = renderer.render("front")
        names = {
            model.geom(g.objid).name
            for g in renderer._scene.geoms[: renderer._scene.ngeom]
            if g.type == mujoco.mjtGeom.mjGEOM_NONE
        }
        # the rod's centre is outside the view but its near end is inside: kept
        assert names == {"behind", "aside"}
        renderer.cull = False
        assert culled.tobytes() == renderer.render("front").tobytes()
        magenta = (culled[..., 0] > 150) & (culled[..., 2] > 150) & (culled[..., 1] < 100)
        assert magenta[:, 48:].any()  # the rod's visible end, at the right edge
    finally:
        renderer.close()
    default = _mujoco.CameraRenderer(model, data, 64, 64, quality="default")
    try:
        assert not default.cull  # through shadows or reflections an unseen geom can show
    finally:
        default.close()


@pytest.mark.robosuite
def test_robosuite_view_culling_keeps_frames_byte_identical():
    import mujoco

    env = gym.make(_RS)
    try:
        env.reset(seed=2)
        raw = env.unwrapped
        renderer = raw._renderer
        rng = np.random.default_rng(0)
        dropped = 0
        for _ in range(8):
            obs = env.step(rng.uniform(-1, 1, 7).astype(np.float32))[0]
            scene = renderer._scene
            none = mujoco.mjtGeom.mjGEOM_NONE
            dropped += sum(g.type == none for g in scene.geoms[: scene.ngeom])  # eye_in_hand
            renderer.cull = False
            plain = raw._sim_render_cameras()
            renderer.cull = True
            for cam in raw.cameras:
                assert obs[f"rgb_{cam}"].tobytes() == plain[cam].tobytes(), cam
        assert dropped > 8 * 20  # most of the arm is out of the wrist camera's view
    finally:
        env.close()
