"""MuJoCo rendering and state helpers shared by the Meta-World and robosuite adapters.

Written once here, used by both backends:

- :func:`ensure_mujoco_gl` picks ``MUJOCO_GL`` when the user has not (``egl``, else
  ``osmesa``, else a clear error). It must run before ``mujoco`` is first imported, so the
  adapters call it (through :func:`prepare_rendering`, only when the env will render) from
  the ``_sim_prepare`` hook, which :class:`~stagegym.core.StageEnv` runs before it imports
  the simulator.
- :class:`CameraRenderer` owns one OpenGL context and one MuJoCo render context per env.
  It makes its context current before every frame (several envs in one process each render
  their own scene), applies the fast settings (no MSAA, no shadow map, no planar
  reflections: several times cheaper on a CPU rasteriser) or leaves the model's own
  (``quality="default"``), and returns images upright. With the fast settings it also leaves
  out of each frame the geoms wholly outside the camera's view (the same image: a CPU
  rasteriser transforms every vertex it is given, seen or not).
  It owns its context, so a simulator that rebuilds its own renderer cannot lose the settings.
- Renderers are made at an env's first frame, not when it is built, so that
  ``gym.make_vec(..., vectorization_mode="async")`` (which builds a throwaway env in the
  parent, then forks) works. A process that has already rendered must not fork workers that
  render (neither EGL's nor OSMesa's state survives ``fork``: the child's first frame would
  wait forever), so a fork child of a process that rendered raises
  :class:`~stagegym.core.RendererForkError` naming the fix, ``vector_kwargs={"context":
  "spawn"}``.
- :func:`get_physics_state` / :func:`set_physics_state`: the full MuJoCo integration state
  (time, qpos, qvel, act, warm start, controls, applied forces, mocap poses, ...) as one flat
  float64 vector, so that a restored state steps on exactly as the original did.

Example:
    >>> RENDER_QUALITIES
    ('fast', 'default')
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from stagegym.core import StageEnv, renderer_fork_message
from stagegym.errors import MujocoGLError, RendererForkError

__all__ = [
    "FAST_SCENE_FLAGS_OFF",
    "GL_BACKENDS",
    "RENDER_QUALITIES",
    "CameraRenderer",
    "MujocoStageEnv",
    "ensure_mujoco_gl",
    "get_physics_state",
    "physics_state_size",
    "prepare_rendering",
    "set_physics_state",
]

RENDER_QUALITIES = ("fast", "default")

# pid of the process that made this module's first OpenGL context: its fork children inherit
# a driver state they cannot use (see the module docstring on fork)
_GL_PID: int | None = None


def prepare_rendering(
    task_id: str, render_quality: str, cameras: Sequence[str], render_mode: str | None
) -> None:
    """Check ``render_quality`` and choose ``MUJOCO_GL`` for an env about to be built.

    Both simulators read ``MUJOCO_GL`` when mujoco is first imported, so this runs before the
    simulator import of :class:`~stagegym.core.StageEnv` (from its ``_sim_prepare`` hook, after
    the look-up that names a missing extra, with
    the cameras the env observes); an env that will never render (no cameras, as with
    ``obs_mode="state"``, and no ``render_mode``) leaves ``MUJOCO_GL`` alone.
    """
    if render_quality not in RENDER_QUALITIES:
        raise ValueError(
            f"{task_id}: render_quality must be one of {RENDER_QUALITIES}, got {render_quality!r}"
        )
    if render_mode is not None or len(cameras) > 0:
        ensure_mujoco_gl()


#: ``mjtRndFlag`` members the fast quality switches off: the shadow map and planar reflections
#: (each reflective surface re-renders the scene mirrored); together with MSAA off they make a
#: frame 2-8x cheaper on a CPU rasteriser (see benchmarks/bench_mujoco.py)
FAST_SCENE_FLAGS_OFF = ("mjRND_SHADOW", "mjRND_REFLECTION")
_OBJ_GEOM = 5  # mujoco.mjtObj.mjOBJ_GEOM, checked in CameraRenderer.__init__
_GEOM_NONE = 1001  # mujoco.mjtGeom.mjGEOM_NONE: a scene geom that mjr_render skips
#: headless OpenGL backends tried, in order, when ``MUJOCO_GL`` is unset
GL_BACKENDS = ("egl", "osmesa")

_PROBE = (
    "import os, sys\n"
    "os.environ['MUJOCO_GL'] = os.environ['PYOPENGL_PLATFORM'] = sys.argv[1]\n"
    "import importlib\n"
    "ctx = importlib.import_module('mujoco.' + sys.argv[1]).GLContext(16, 16)\n"
    "ctx.make_current()\n"
    "ctx.free()\n"
)


def _probe(backend: str) -> str | None:
    """None if ``backend`` can create a context, else the reason it cannot.

    The probe runs in a child process because a failed attempt leaves PyOpenGL bound to that
    platform for the rest of this process."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, backend],
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return str(exc)
    if done.returncode == 0:
        return None
    lines = done.stderr.strip().splitlines()
    return lines[-1] if lines else f"exit status {done.returncode}"


def ensure_mujoco_gl() -> str:
    """Return the MuJoCo OpenGL backend, choosing one when ``MUJOCO_GL`` is unset.

    A user's ``MUJOCO_GL`` is respected as is. Otherwise ``egl`` is used if it can create a
    context, else ``osmesa``; the choice is written to ``MUJOCO_GL`` (and
    ``PYOPENGL_PLATFORM``) so that child processes (async vector envs) inherit it without
    probing again. Raises :class:`MujocoGLError` naming the packages to install."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        return chosen
    # Even if mujoco is already imported (its own GLContext then defaults to glfw), the
    # choice still counts: CameraRenderer imports the chosen backend module directly.
    reasons = {}
    for backend in GL_BACKENDS:
        reason = _probe(backend)
        if reason is None:
            os.environ["MUJOCO_GL"] = backend
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
        reasons[backend] = reason
    detail = "; ".join(f"{b}: {r}" for b, r in reasons.items())
    raise MujocoGLError(
        "MuJoCo rendering needs a headless OpenGL backend and none works "
        f"({detail}). Install EGL (Debian/Ubuntu: apt-get install libegl1 libegl-mesa0 "
        "libgl1-mesa-dri) or OSMesa (libosmesa6), or set MUJOCO_GL yourself."
    )


def _gl_context(backend: str, width: int, height: int, owner: str = "a MuJoCo env") -> Any:
    """A new offscreen context; refused in a fork child of a process that made one before,
    where it would hang (EGL) or crash instead of rendering."""
    global _GL_PID
    import importlib

    if backend not in ("egl", "osmesa", "glfw"):
        raise MujocoGLError(
            f"MUJOCO_GL={backend!r} is not supported for offscreen rendering; "
            "use 'egl', 'osmesa' or 'glfw'"
        )
    if _GL_PID is not None and os.getpid() != _GL_PID:
        raise RendererForkError(
            renderer_fork_message(owner, f"a MuJoCo OpenGL context ({backend})", _GL_PID)
        )
    try:
        module = importlib.import_module(f"mujoco.{backend}")
        context = module.GLContext(width, height)
    except Exception as exc:  # GL failures come as many types; re-raised with the cause
        raise MujocoGLError(
            f"Could not create a MuJoCo OpenGL context with MUJOCO_GL={backend!r}: {exc}"
        ) from exc
    _GL_PID = os.getpid()
    return context


class CameraRenderer:
    """Render named MuJoCo cameras of one ``(model, data)`` pair into upright uint8 images.

    ``quality="fast"`` turns multisampling off (``model.vis.quality.offsamples = 0``, set
    before the render context is made, which is when MuJoCo reads it), the shadow map and
    planar reflections off (:data:`FAST_SCENE_FLAGS_OFF` in this renderer's own scene, which
    nothing else resets). ``free_cameras`` names views that no model camera gives (a free
    camera's ``lookat``, ``distance``, ``azimuth``, ``elevation``, as a viewer sets them);
    :meth:`camera_frame` returns the pose a view was last drawn from.
    ``quality="default"`` keeps the model's settings. ``rotate`` names cameras mounted upside
    down, whose upright view is a 180-degree rotation. ``cull`` (fast quality only) leaves
    out of each frame the geoms wholly outside the camera's view: the same image for less
    work, worth it where much of the model is out of view (a wrist camera); a camera that
    always sees the whole scene only pays the check (~0.5 ms a frame).

    Example (a red ball above a blue floor, seen from the side):
        >>> import mujoco
        >>> xml = '''<mujoco><worldbody><light pos="0 0 3"/>
        ...   <camera name="side" pos="0 -2 0.5" xyaxes="1 0 0 0 0 1"/>
        ...   <geom type="plane" size="3 3 .1" rgba="0 0 1 1"/>
        ...   <geom type="sphere" pos="0 0 0.9" size=".15" rgba="1 0 0 1"/>
        ... </worldbody></mujoco>'''
        >>> model = mujoco.MjModel.from_xml_string(xml)
        >>> data = mujoco.MjData(model)
        >>> mujoco.mj_forward(model, data)
        >>> renderer = CameraRenderer(model, data, 64, 64)
        >>> img = renderer.render("side")
        >>> red = (img[..., 0] > 150) & (img[..., 2] < 100)
        >>> bool(red[:32].any()), bool(red[32:].any())  # the ball is in the upper half
        (True, False)
        >>> renderer.close()
    """

    def __init__(
        self,
        model: Any,
        data: Any,
        width: int,
        height: int,
        *,
        quality: str = "fast",
        rotate: tuple[str, ...] = (),
        max_geom: int = 2000,
        cull: bool = True,
        owner: str = "a MuJoCo env",
        free_cameras: Mapping[str, Mapping[str, Any]] | None = None,
    ) -> None:
        if quality not in RENDER_QUALITIES:
            raise ValueError(f"render_quality must be one of {RENDER_QUALITIES}, got {quality!r}")
        import mujoco

        self._mj = mujoco
        if (mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtGeom.mjGEOM_NONE) != (_OBJ_GEOM, _GEOM_NONE):
            raise RuntimeError("this MuJoCo numbers its object/geom types differently")
        self.model = model
        self.data = data
        self.width = int(width)
        self.height = int(height)
        self.quality = quality
        self._rotate = frozenset(rotate)
        #: skip the geoms wholly outside the camera's view (see _cull_outside_view); only with
        #: the shadow map and reflections off, through which an unseen geom can still show
        self.cull = cull and quality == "fast"
        self._box_centre, self._box_half = _geom_boxes(model)
        self._cullable = _worth_culling(model) & (self._box_half[:, 0] < np.inf)
        self._slot_count = -1  # scene slots of the cullable geoms, mapped at the first frame
        self._slots = self._slot_ids = np.zeros(0, dtype=np.intp)
        # The offscreen buffer must hold the largest image we will ask for.
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), self.width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), self.height)
        if quality == "fast":
            model.vis.quality.offsamples = 0
        self._backend = ensure_mujoco_gl()
        self._gl = _gl_context(self._backend, self.width, self.height, owner)
        self._gl.make_current()
        self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        if quality == "fast":
            for flag in FAST_SCENE_FLAGS_OFF:
                self._scene.flags[getattr(mujoco.mjtRndFlag, flag)] = 0
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._camera_ids: dict[str, int] = {}
        #: named views with no camera in the model: name -> mjvCamera fields of a free camera
        #: (``lookat``, ``distance``, ``azimuth``, ``elevation``)
        self.free_cameras = {k: dict(v) for k, v in (free_cameras or {}).items()}
        # Free the context before mujoco.egl's own exit hook terminates the EGL display
        # (hooks run last-registered first); freed later, the GL context's __del__ raises.
        self._resources = [self._gl, self._context]
        self._exit_hook = _release_hook(self._resources)
        atexit.register(self._exit_hook)

    @property
    def option(self) -> Any:
        """The ``mjvOption`` used for every frame (geom groups, site visibility, ...)."""
        return self._option

    def camera_id(self, camera: str) -> int:
        if camera not in self._camera_ids:
            cam_id = self._mj.mj_name2id(self.model, self._mj.mjtObj.mjOBJ_CAMERA, camera)
            if cam_id < 0:
                names = [self.model.camera(i).name for i in range(self.model.ncam)]
                raise ValueError(f"No camera {camera!r} in the model; cameras: {names}")
            self._camera_ids[camera] = cam_id
        return self._camera_ids[camera]

    def render(self, camera: str) -> np.ndarray:
        """A new upright ``(height, width, 3)`` uint8 image from the named camera."""
        if self._gl is None:
            raise RuntimeError("CameraRenderer.render() called after close()")
        mj = self._mj
        free = self.free_cameras.get(camera)
        if free is None:
            self._camera.type = mj.mjtCamera.mjCAMERA_FIXED
            self._camera.fixedcamid = self.camera_id(camera)
        else:
            self._camera.type = mj.mjtCamera.mjCAMERA_FREE
            self._camera.lookat[:] = free["lookat"]
            self._camera.distance = free["distance"]
            self._camera.azimuth = free["azimuth"]
            self._camera.elevation = free["elevation"]
        # Another env in this process may have made its own context current since our last
        # frame; rendering without this draws into (or reads from) the wrong scene.
        self._gl.make_current()
        mj.mjv_updateScene(
            self.model,
            self.data,
            self._option,
            None,
            self._camera,
            mj.mjtCatBit.mjCAT_ALL,
            self._scene,
        )
        if self.cull and free is None:  # the frustum test reads a model camera's pose
            self._cull_outside_view()
        mj.mjr_render(self._viewport, self._scene, self._context)
        mj.mjr_readPixels(self._rgb, None, self._viewport, self._context)
        # OpenGL rows run bottom-up: a vertical flip makes a normally mounted camera upright;
        # a camera mounted upside down needs the full 180 degrees (flip + mirror), which from
        # the raw buffer is just the mirror.
        if camera in self._rotate:
            # one channel at a time: numpy then copies whole reversed rows, 3x faster than
            # ``[:, ::-1].copy()``, which loops over 3-byte pixels
            upright = np.empty_like(self._rgb)
            for channel in range(3):
                upright[:, :, channel] = self._rgb[:, ::-1, channel]
            return upright
        return self._rgb[::-1].copy()

    def camera_frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(position, forward, up)`` in the world of the view last rendered (free cameras
        included: their pose exists only in the scene MuJoCo built for that frame)."""
        cam = self._scene.camera[0]
        pos = 0.5 * (np.asarray(cam.pos) + np.asarray(self._scene.camera[1].pos))
        return pos, np.asarray(cam.forward, np.float64), np.asarray(cam.up, np.float64)

    def _cull_outside_view(self) -> None:
        """Drop from this frame's scene the geoms that lie wholly outside the camera's view.

        The image is unchanged (such a geom covers no pixel, and with the shadow map and
        reflections off it affects no other pixel either), but a CPU rasteriser transforms
        and lights every vertex it is given, seen or not: the Panda's visual meshes alone
        have ~170k triangles, most of them out of a wrist camera's view. Each geom is
        bounded by its box in its own frame (:func:`_geom_boxes`); it is dropped when that
        box lies beyond one of the frustum's side planes or behind its near plane.
        """
        scene = self._scene
        geoms = scene.geoms
        if scene.ngeom != self._slot_count:
            self._map_slots()
        if not self._slot_ids.size:
            return
        ids = self._slot_ids
        cam_id = self._camera.fixedcamid
        rot_cam = self.data.cam_xmat[cam_id].reshape(3, 3)
        # a camera looks down its -z axis with +y up (the scene's two stereo eyes sit ipd
        # apart either side of this point; a mono frame is drawn from their midpoint)
        right, up, forward = rot_cam[:, 0], rot_cam[:, 1], -rot_cam[:, 2]
        gl_cam = scene.camera[0]
        near, top, bottom = gl_cam.frustum_near, gl_cam.frustum_top, gl_cam.frustum_bottom
        # MuJoCo fills a zero frustum width in from the viewport's aspect ratio
        half = gl_cam.frustum_width or 0.5 * (top - bottom) * self.width / self.height
        left, rightmost = gl_cam.frustum_center - half, gl_cam.frustum_center + half
        # outward normals of the near plane and the four side planes (through the eye)
        normals = np.array(
            [
                -forward,
                near * right - rightmost * forward,
                -near * right + left * forward,
                near * up - top * forward,
                -near * up + bottom * forward,
            ]
        )
        normals /= np.sqrt((normals * normals).sum(1, keepdims=True))
        # per geom and plane: the box's axes along the normal, (geoms, 3 axes, 5 planes)
        along = self.data.geom_xmat[ids].reshape(-1, 3, 3).transpose(0, 2, 1) @ normals.T
        centre = self._box_centre[ids]
        # signed distance of the box centre beyond each plane (the near plane lies `near`
        # in front of the eye) and the box's reach along its normal
        beyond = (self.data.geom_xpos[ids] - self.data.cam_xpos[cam_id]) @ normals.T
        beyond += (centre[:, :, None] * along).sum(1)
        beyond[:, 0] += near
        reach = (np.abs(along) * self._box_half[ids, :, None]).sum(1)
        outside = (beyond > reach * 1.05 + 1e-3).any(axis=1)
        for slot, gid in zip(self._slots[outside].tolist(), ids[outside].tolist(), strict=True):
            geom = geoms[slot]
            # the slot map was made at an earlier frame: cull only what it still names
            if geom.objtype == _OBJ_GEOM and geom.objid == gid:
                geom.type = _GEOM_NONE
            else:
                self._slot_count = -1  # remap at the next frame

    def _map_slots(self) -> None:
        """Note which scene slots hold which cullable model geoms (the scene lists them in
        the same order at every frame while the set of drawn geoms stays the same)."""
        slots, ids = [], []
        geoms = self._scene.geoms
        for i in range(self._scene.ngeom):
            geom = geoms[i]
            if geom.objtype == _OBJ_GEOM and self._cullable[geom.objid]:
                slots.append(i)
                ids.append(geom.objid)
        self._slots = np.asarray(slots, dtype=np.intp)
        self._slot_ids = np.asarray(ids, dtype=np.intp)
        self._slot_count = self._scene.ngeom

    def close(self) -> None:
        """Free the GL resources (idempotent)."""
        if self._gl is None:
            return
        self._gl = None
        atexit.unregister(self._exit_hook)
        self._exit_hook()

    def __del__(self) -> None:
        if getattr(self, "_gl", None) is not None:
            self.close()


def _geom_boxes(model: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per geom, a box in its own frame holding everything drawn for it: ``(centre, half
    sizes)``, each ``(ngeom, 3)``. Meshes get the box of their vertices; other shapes
    MuJoCo's ``geom_aabb``; planes and height fields an infinite one (never culled)."""
    import mujoco

    aabb = np.asarray(model.geom_aabb, dtype=np.float64).reshape(model.ngeom, 6)
    centre, half = aabb[:, :3].copy(), aabb[:, 3:].copy()
    for g in range(model.ngeom):
        kind = model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = model.geom_dataid[g]
            start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            verts = np.asarray(model.mesh_vert[start : start + count], dtype=np.float64)
            low, high = verts.min(0), verts.max(0)
            centre[g], half[g] = (low + high) / 2, (high - low) / 2
        elif kind in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD):
            half[g] = np.inf
    return centre, half


#: fewest triangles that make a mesh worth testing against the view (the test itself costs
#: a few microseconds a geom; a box or a small mesh is drawn faster than that)
_CULL_MIN_FACES = 200


def _worth_culling(model: Any) -> np.ndarray:
    """Per geom: drawn with enough triangles to be worth leaving out when out of view
    (meshes of :data:`_CULL_MIN_FACES` or more; spheres, capsules, cylinders and
    ellipsoids, which MuJoCo tessellates into hundreds)."""
    import mujoco

    kinds = mujoco.mjtGeom
    round_kinds = (
        kinds.mjGEOM_SPHERE,
        kinds.mjGEOM_CAPSULE,
        kinds.mjGEOM_CYLINDER,
        kinds.mjGEOM_ELLIPSOID,
    )
    worth = np.isin(model.geom_type, round_kinds)
    meshes = model.geom_type == kinds.mjGEOM_MESH
    faces = np.zeros(model.ngeom, dtype=np.int64)
    faces[meshes] = model.mesh_facenum[model.geom_dataid[meshes]]
    return worth | (faces >= _CULL_MIN_FACES)


def _release_hook(resources: list[Any]) -> Any:
    """A callable freeing ``[gl_context, mjr_context]`` once; it holds no renderer reference,
    so an exit hook does not keep the renderer alive."""

    def release() -> None:
        gl, context = resources
        if gl is None:
            return
        resources[:] = [None, None]
        try:
            gl.make_current()
            context.free()
        finally:
            gl.free()

    return release


def get_physics_state(model: Any, data: Any) -> np.ndarray:
    """The full MuJoCo integration state (``mjSTATE_INTEGRATION``) as flat float64."""
    import mujoco

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(model, spec), dtype=np.float64)
    mujoco.mj_getState(model, data, state, spec)
    return state


def physics_state_size(model: Any) -> int:
    import mujoco

    return int(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION))


def set_physics_state(model: Any, data: Any, state: np.ndarray) -> None:
    """Restore a :func:`get_physics_state` vector and recompute derived quantities."""
    import mujoco

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    expected = mujoco.mj_stateSize(model, spec)
    state = np.ascontiguousarray(state, dtype=np.float64)
    if state.shape != (expected,):
        raise ValueError(f"MuJoCo state has shape {state.shape}, expected ({expected},)")
    mujoco.mj_setState(model, data, state, spec)
    mujoco.mj_forward(model, data)  # positions, contacts, sensors for the observation
    # mj_forward's constraint solve overwrites qacc_warmstart, which seeds the next step's
    # solve; put the saved one back, or the replay drifts (by ~1e-35, but drifts).
    mujoco.mj_setState(model, data, state, spec)


class MujocoStageEnv(StageEnv):
    """Base of the Meta-World and robosuite adapters: a simulator env held in ``self._env``,
    cameras drawn by one :class:`CameraRenderer` (``self._renderer``, made at the first frame).

    Extra keyword: ``render_quality``, ``"fast"`` (default: MSAA, shadows and reflections off)
    or ``"default"`` (the model's own settings).
    """

    _sim_modules = ("mujoco",)

    def __init__(self, *, render_quality: str = "fast", **kwargs: Any) -> None:
        """``render_quality`` here; every other keyword is :class:`~stagegym.core.StageEnv`'s."""
        self.render_quality = render_quality
        self._renderer: CameraRenderer | None = None
        super().__init__(**kwargs)

    def _sim_prepare(self) -> None:
        prepare_rendering(self.task.id, self.render_quality, self.cameras, self.render_mode)

    @property
    def sim_env(self) -> Any:
        """The underlying simulator env (privileged access for experts and tests)."""
        return self._env

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        env = getattr(self, "_env", None)
        if env is not None:
            env.close()
        super().close()
