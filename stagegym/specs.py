"""The task table: the single source of truth for every StageGym task.

Each :class:`TaskSpec` names the backend simulator env, the number of stages ``N`` (counting
success), the stage flag names, the cameras and image size, the action dimension, the action
repeat, the horizon and the paper's demonstration count. Registration, the CLI, the demo
format and the tests all read this table; nothing else lists tasks.

Example:
    >>> from stagegym.specs import TASKS, get_spec
    >>> get_spec("StageGym/PegInsertion-v0").num_stages
    3
    >>> sum(spec.in_paper for spec in TASKS.values())
    16
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field

from stagegym.errors import UnknownTaskError

__all__ = [
    "BACKENDS",
    "NAMESPACE",
    "TASKS",
    "TaskSpec",
    "get_spec",
    "suggest_ids",
    "task_id",
]

NAMESPACE = "StageGym"

#: backend name -> (import name that must be importable, pip extra that installs it, label)
BACKENDS: dict[str, tuple[str | None, str | None, str]] = {
    "builtin": (None, None, "built-in (numpy)"),
    "maniskill": ("mani_skill", "maniskill", "ManiSkill3"),
    "metaworld": ("metaworld", "metaworld", "Meta-World"),
    "robosuite": ("robosuite", "robosuite", "robosuite"),
    "robotics": ("gymnasium_robotics", "robotics", "Gymnasium-Robotics"),
}


@dataclass(frozen=True)
class TaskSpec:
    """One row of the task table.

    Example:
        >>> spec = get_spec("PickPlace")
        >>> spec.id, spec.stage_names, spec.cameras
        ('StageGym/PickPlace-v0', ('cube_grasped', 'cube_near_goal', 'success'), ('base', 'hand'))
    """

    name: str
    """Task name; the Gymnasium id is ``StageGym/<name>-v0``."""
    backend: str
    """Key of :data:`BACKENDS`: which simulator runs the task."""
    backend_id: str
    """The simulator's own env id (e.g. ``PegInsertionSide-v1``)."""
    stage_names: tuple[str, ...]
    """Names of the N stage conditions; the last is always ``success``."""
    cameras: tuple[str, ...]
    """Default cameras; each becomes an ``rgb_<camera>`` observation key."""
    image_size: int
    """Default square image size in pixels."""
    action_dim: int
    """Size of the ``Box(-1, 1)`` action space."""
    action_repeat: int
    """Simulator control steps per agent step."""
    entry_point: str
    """``module:Class`` implementing the task (imported only when the task is made)."""
    paper_demos: int = 0
    """Demonstrations the DEMO3 paper used for this task (0: not in the paper)."""
    horizon: int = 100
    """Agent steps per episode; ``truncated`` is True at this step."""
    in_paper: bool = True
    """Whether the task is one of the paper's 16."""
    tags: tuple[str, ...] = field(default_factory=tuple)
    """Free-form labels (domain, e.g. ``"manipulation"``, ``"humanoid"``)."""

    @property
    def id(self) -> str:
        return task_id(self.name)

    @property
    def num_stages(self) -> int:
        """N: the number of stage conditions, counting success."""
        return len(self.stage_names)

    @property
    def extra(self) -> str | None:
        """The pip extra that installs this task's simulator."""
        return BACKENDS[self.backend][1]

    @property
    def simulator(self) -> str:
        return BACKENDS[self.backend][2]

    def task_class(self) -> type:
        """The env class of :attr:`entry_point` (its module imports no simulator).

        Example:
            >>> get_spec("ToyPickPlace").task_class().__name__
            'ToyPickPlace'
        """
        import importlib

        module_name, class_name = self.entry_point.split(":")
        return getattr(importlib.import_module(module_name), class_name)

    def is_installed(self) -> bool:
        """True when the simulator package can be imported (checked without importing it)."""
        import importlib.util

        module = BACKENDS[self.backend][0]
        return module is None or importlib.util.find_spec(module) is not None


def task_id(name: str) -> str:
    return f"{NAMESPACE}/{name}-v0"


def _ms(name, backend_id, stages, demos, *, cameras=("base", "hand"), action_dim=7, tags=()):
    return TaskSpec(
        name=name,
        backend="maniskill",
        backend_id=backend_id,
        stage_names=(*stages, "success"),
        cameras=cameras,
        image_size=128,
        action_dim=action_dim,
        action_repeat=2,
        entry_point=f"stagegym.envs.maniskill:{name}",
        paper_demos=demos,
        tags=tags,
    )


def _mw(name, backend_id, stage):
    return TaskSpec(
        name=name,
        backend="metaworld",
        backend_id=backend_id,
        stage_names=(stage, "success"),
        cameras=("front",),
        image_size=224,
        action_dim=4,
        action_repeat=2,
        entry_point=f"stagegym.envs.metaworld:{name}",
        paper_demos=5,
        tags=("manipulation",),
    )


def _rs(name, backend_id, demos):
    return TaskSpec(
        name=name,
        backend="robosuite",
        backend_id=backend_id,
        stage_names=("success",),
        cameras=("agentview", "eye_in_hand"),
        image_size=128,
        action_dim=7,
        action_repeat=1,
        entry_point=f"stagegym.envs.robosuite:{name}",
        paper_demos=demos,
        tags=("manipulation",),
    )


_MANIP = ("manipulation",)
_HUMANOID = ("humanoid",)
_G1 = {"cameras": ("head", "base"), "action_dim": 25, "tags": _HUMANOID}

_ALL: tuple[TaskSpec, ...] = (
    _ms("PegInsertion", "PegInsertionSide-v1", ("peg_grasped", "peg_aligned"), 100, tags=_MANIP),
    _ms("PickPlace", "PickCube-v1", ("cube_grasped", "cube_near_goal"), 100, tags=_MANIP),
    _ms("StackCube", "StackCube-v1", ("cubeA_grasped", "cubeA_above_cubeB"), 25, tags=_MANIP),
    _ms("PokeCube", "PokeCube-v1", ("peg_grasped", "peg_touching_cube"), 5, tags=_MANIP),
    _ms("LiftPegUpright", "LiftPegUpright-v1", ("peg_grasped", "peg_upright"), 5, tags=_MANIP),
    _ms(
        "HumanoidPlaceApple",
        "UnitreeG1PlaceAppleInBowl-v1",
        ("apple_grasped", "apple_above_bowl"),
        5,
        **_G1,
    ),
    _ms(
        "HumanoidTransportBox",
        "UnitreeG1TransportBox-v1",
        ("box_grasped", "box_above_table2"),
        5,
        **_G1,
    ),
    _mw("MetaWorldAssembly", "assembly-v3", "hook_grasped"),
    _mw("MetaWorldPegInsertSide", "peg-insert-side-v3", "peg_grasped"),
    _mw("MetaWorldStickPush", "stick-push-v3", "stick_grasped"),
    _mw("MetaWorldStickPull", "stick-pull-v3", "stick_grasped"),
    _mw("MetaWorldPickPlace", "pick-place-v3", "cube_grasped"),
    _rs("RobosuiteLift", "Lift", 5),
    _rs("RobosuiteDoor", "Door", 10),
    _rs("RobosuitePickPlaceCan", "PickPlaceCan", 10),
    _rs("RobosuiteStack", "Stack", 20),
    # Beyond the paper: Gymnasium-Robotics
    TaskSpec(
        name="FrankaKitchen",
        backend="robotics",
        backend_id="FrankaKitchen-v1",
        stage_names=("microwave_open", "kettle_moved", "light_switch_on", "success"),
        cameras=("front",),
        image_size=128,
        action_dim=9,
        action_repeat=1,
        # four subtasks at 12.5 Hz need more than 100 steps: FrankaKitchen's own limit
        horizon=280,
        entry_point="stagegym.envs.robotics:FrankaKitchen",
        in_paper=False,
        tags=("manipulation",),
    ),
    TaskSpec(
        name="FetchPickAndPlace",
        backend="robotics",
        backend_id="FetchPickAndPlace-v4",
        stage_names=("object_grasped", "object_lifted", "success"),
        cameras=("front",),
        image_size=128,
        action_dim=4,
        action_repeat=1,
        entry_point="stagegym.envs.robotics:FetchPickAndPlace",
        in_paper=False,
        tags=("manipulation",),
    ),
    TaskSpec(
        name="ToyPickPlace",
        backend="builtin",
        backend_id="toy-pick-place",
        stage_names=("block_grasped", "success"),
        cameras=("top", "hand"),
        image_size=64,
        action_dim=3,
        action_repeat=2,
        entry_point="stagegym.envs.toy:ToyPickPlace",
        in_paper=False,
        tags=("builtin",),
    ),
    TaskSpec(
        name="ToyStack",
        backend="builtin",
        backend_id="toy-stack",
        stage_names=("block_a_grasped", "block_a_above_b", "success"),
        cameras=("top", "hand"),
        image_size=64,
        action_dim=3,
        action_repeat=2,
        # at half the toy's speed its expert needs 17-55 steps (mean 34 over 100 seeds)
        horizon=150,
        entry_point="stagegym.envs.toy_stack:ToyStack",
        in_paper=False,
        tags=("builtin",),
    ),
)

#: id -> spec, in table order
TASKS: dict[str, TaskSpec] = {spec.id: spec for spec in _ALL}


def suggest_ids(query: str, n: int = 3) -> list[str]:
    """The known ids closest to ``query`` (which may be an id or a bare name)."""
    known = list(TASKS)
    lowered = {i.lower(): i for i in known}
    candidates = difflib.get_close_matches(query.lower(), lowered, n=n, cutoff=0.5)
    if not candidates:  # a bare name such as "PegInsertoin"
        candidates = difflib.get_close_matches(task_id(query).lower(), lowered, n=n, cutoff=0.5)
    return [lowered[c] for c in candidates]


def get_spec(id_or_name: str) -> TaskSpec:
    """The spec for a full id (``StageGym/PickPlace-v0``, optionally ``stagegym:``-prefixed) or
    a bare task name (``PickPlace``). Raises :class:`UnknownTaskError` with suggestions."""
    key = id_or_name.removeprefix("stagegym:")
    if key in TASKS:
        return TASKS[key]
    if task_id(key) in TASKS:
        return TASKS[task_id(key)]
    hints = suggest_ids(key)
    hint = f" Did you mean {', '.join(repr(h) for h in hints)}?" if hints else ""
    raise UnknownTaskError(
        f"Unknown StageGym task {id_or_name!r}.{hint} Known ids: {', '.join(TASKS)}"
    )
