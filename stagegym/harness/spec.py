"""The sweep spec: methods x tasks x seeds at a budget, from a YAML/JSON file or CLI flags.

A spec file holds the fields of :class:`SweepSpec`; anything left out takes its default:

.. code-block:: yaml

    methods: [demo3, tdmpc2, sac+reward, sac+demos]
    tasks: [maniskill, MetaWorldAssembly]   # names, ids, "all", a backend or a tag
    seeds: 1-5                               # a list, "1,2,3" or an inclusive range "1-5"
    steps: paper                             # or an int for every task
    eval_episodes: 10
    extra_args:
      demo3: --model-size 5M --obs rgb
    jobs: 4

A method may carry a variant label, ``demo3@anneal5k``: the method ``demo3`` with the flags
of ``extra_args["demo3"]`` followed by those of ``extra_args["demo3@anneal5k"]`` (the later
flag wins), in runs of its own (``<Task>-demo3_anneal5k-s<seed>``) and report rows of its
own, so an ablation runs beside its base method in one sweep and one report.

``steps: paper`` is the DEMO3 paper's budget per backend (:data:`PAPER_BUDGETS`): 500k
interactions on ManiSkill (100k on the humanoid tasks), 500k on Meta-World, 100k on
robosuite, and a small budget on the built-in toy task.

Every method of a sweep evaluates at the same steps: the learners differ in when they can
(DEMO3 at the end of an episode, past each multiple of ``eval_every`` and past the budget;
SB3 at the step itself), so the plan rounds ``eval_every`` and the budget up to whole
episodes of the task (its horizon; the learners do not end episodes on success), where both
coincide. ``eval_every: 250`` on a 100-step task evaluates every method at 300, 600, ...

Example:
    >>> spec = SweepSpec.from_dict({"methods": ["tdmpc2"], "tasks": ["robosuite"],
    ...                             "seeds": "1-3", "steps": "paper"})
    >>> [(run.name, run.budget) for run in spec.plan()][:2]
    [('RobosuiteLift-tdmpc2-s1', 100000), ('RobosuiteLift-tdmpc2-s2', 100000)]
    >>> len(spec.plan()), spec.plan()[0].eval_every
    (12, 5000)
"""

from __future__ import annotations

import dataclasses
import json
import math
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stagegym.errors import SpecError, UnknownTaskError
from stagegym.extras import require
from stagegym.harness.methods import get_method, run_name
from stagegym.specs import BACKENDS, TASKS, TaskSpec, get_spec

__all__ = [
    "EVALS_PER_RUN",
    "PAPER_BUDGETS",
    "PlannedRun",
    "SweepSpec",
    "base_method",
    "paper_budget",
    "parse_seeds",
    "resolve_tasks",
    "whole_episodes",
]

#: the paper's interaction budget per backend (humanoid tasks: :data:`HUMANOID_BUDGET`)
PAPER_BUDGETS: dict[str, int] = {
    "maniskill": 500_000,
    "metaworld": 500_000,
    "robosuite": 100_000,
    "robotics": 100_000,  # not in the paper: robosuite's budget, the smallest manipulation one
    "builtin": 10_000,  # the toy task is not in the paper: enough to see it learn
}
HUMANOID_BUDGET = 100_000
#: characters a method variant's label may use (it becomes part of a folder name)
_VARIANT_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-")
#: evaluations per run when ``eval_every`` is left to the harness
EVALS_PER_RUN = 20


def whole_episodes(steps: int, spec: TaskSpec) -> int:
    """``steps`` rounded up to whole episodes of ``spec`` (multiples of its horizon).

    Example:
        >>> toy = get_spec("ToyPickPlace")  # 100-step episodes
        >>> whole_episodes(250, toy), whole_episodes(300, toy), whole_episodes(10, toy)
        (300, 300, 100)
    """
    return spec.horizon * max(1, math.ceil(int(steps) / spec.horizon))


def paper_budget(spec: TaskSpec) -> int:
    """The DEMO3 paper's interaction budget for a task.

    Example:
        >>> paper_budget(get_spec("HumanoidPlaceApple")), paper_budget(get_spec("PickPlace"))
        (100000, 500000)
    """
    if "humanoid" in spec.tags:
        return HUMANOID_BUDGET
    return PAPER_BUDGETS[spec.backend]


def base_method(name: str) -> str:
    """The registered method of a sweep's method entry: ``name`` without its ``@variant``
    label (checked: a registered method and a label of letters, digits, ``_ . -``).

    Example:
        >>> base_method("demo3@anneal5k"), base_method("sac+demos")
        ('demo3', 'sac+demos')
    """
    base, at, label = name.partition("@")
    if at and (not label or not set(label) <= _VARIANT_CHARS):
        raise SpecError(
            f"method {name!r}: a variant label after '@' is letters, digits, '_', '.' or '-'"
        )
    try:
        get_method(base)
    except KeyError as exc:
        raise SpecError(str(exc)) from None
    return base


def resolve_tasks(selectors: Sequence[str]) -> list[TaskSpec]:
    """Task specs for names, ids, ``all`` (the paper's 16), a backend name (``metaworld``,
    ``builtin`` ...) or a tag (``humanoid``); table order, each task once.

    Example:
        >>> [s.name for s in resolve_tasks(["humanoid", "ToyPickPlace"])]
        ['HumanoidPlaceApple', 'HumanoidTransportBox', 'ToyPickPlace']
    """
    chosen: set[str] = set()
    tags = {tag for spec in TASKS.values() for tag in spec.tags}
    for selector in selectors:
        if selector == "all":
            chosen.update(i for i, s in TASKS.items() if s.in_paper)
        elif selector in BACKENDS:
            chosen.update(i for i, s in TASKS.items() if s.backend == selector)
        elif selector in tags:
            chosen.update(i for i, s in TASKS.items() if selector in s.tags)
        else:
            try:
                chosen.add(get_spec(selector).id)
            except UnknownTaskError as exc:
                groups = ", ".join(["all", *BACKENDS, *sorted(tags)])
                raise SpecError(f"tasks: {exc} (or a group: {groups})") from None
    return [spec for task, spec in TASKS.items() if task in chosen]


def parse_seeds(value: int | str | Sequence[int | str]) -> list[int]:
    """Seeds from a list, one int, ``"1,2,3"`` or an inclusive range ``"1-5"``.

    Example:
        >>> parse_seeds("1-3"), parse_seeds("4,2"), parse_seeds([7]), parse_seeds(5)
        ([1, 2, 3], [4, 2], [7], [5])
    """
    items = [value] if isinstance(value, int | str) else list(value)
    seeds: list[int] = []
    for item in items:
        for part in str(item).replace(" ", "").split(","):
            low, dash, high = part.partition("-")
            try:
                if dash and low:  # "1-5"; a lone "-3" is a negative seed
                    seeds.extend(range(int(low), int(high) + 1))
                elif part:
                    seeds.append(int(part))
            except ValueError:
                raise SpecError(f"seeds: {part!r} is not an int or a range like 1-5") from None
    if not seeds:
        raise SpecError(f"seeds: no seeds in {value!r}")
    if len(set(seeds)) != len(seeds):
        raise SpecError(f"seeds: {seeds} repeats a seed")
    return seeds


@dataclass(frozen=True)
class PlannedRun:
    """One (method, task, seed) of a sweep with its resolved budget and folder."""

    method: str
    """Method name (a key of :data:`stagegym.harness.methods.METHODS`), with its
    ``@variant`` label if it has one."""
    task: str
    """Full task id."""
    seed: int
    """The learner's seed."""
    budget: int
    """Environment interactions to train for."""
    eval_every: int
    """Interactions between evaluations."""
    eval_episodes: int
    """Episodes per evaluation."""
    extra: tuple[str, ...]
    """Extra flags for this method's command."""
    runs_dir: Path
    """``<sweep_dir>/runs``: the learner's ``--run-dir``."""

    @property
    def name(self) -> str:
        return run_name(get_spec(self.task).name, self.method, self.seed)

    @property
    def path(self) -> Path:
        """The run's own folder (results.json, log.txt, checkpoints)."""
        return self.runs_dir / self.name

    def command(self, *, resume: bool) -> list[str]:
        return get_method(base_method(self.method)).command(
            task=self.task,
            seed=self.seed,
            steps=self.budget,
            run_dir=self.runs_dir,
            run_name=self.name,
            eval_every=self.eval_every,
            eval_episodes=self.eval_episodes,
            resume=resume,
            extra=self.extra,
        )


def _split_args(method: str, value: str | Sequence[str]) -> tuple[str, ...]:
    if isinstance(value, str):
        return tuple(shlex.split(value))
    if not all(isinstance(v, str) for v in value):
        raise SpecError(f"extra_args[{method!r}]: expected a string or a list of strings")
    return tuple(value)


@dataclass
class SweepSpec:
    """What a sweep runs: every method on every task with every seed.

    Example:
        >>> spec = SweepSpec(methods=["sac"], tasks=["ToyPickPlace"], seeds=[1, 2], steps=500)
        >>> [run.name for run in spec.plan()]
        ['ToyPickPlace-sac-s1', 'ToyPickPlace-sac-s2']
    """

    methods: list[str] = field(default_factory=lambda: ["demo3"])
    """Method names (``stagegym harness methods`` lists them), each optionally with a
    ``@variant`` label (see the module docstring)."""
    tasks: list[str] = field(default_factory=lambda: ["all"])
    """Task names or ids, ``all`` (the paper's 16), a backend name or a tag."""
    seeds: list[int] = field(default_factory=lambda: [1, 2, 3])
    """Seeds, each trained once per (method, task)."""
    steps: int | str = "paper"
    """Interactions per run: an int for every task, or ``paper`` (:func:`paper_budget`);
    the plan rounds it up to whole episodes of each task."""
    eval_every: int | None = None
    """Interactions between evaluations, rounded up to whole episodes (None: ``budget / 20``
    rounded up to whole episodes)."""
    eval_episodes: int = 10
    """Episodes per evaluation (the paper's success rates are over 10)."""
    extra_args: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Method name -> extra flags for its command (a shell-quoted string or a list); a
    variant's (``demo3@anneal5k``) come after its base method's."""
    jobs: int = 1
    """Runs at once on the local backend (each sets ``OMP_NUM_THREADS=1`` unless set)."""
    sweep_dir: str = "runs/sweep"
    """Where the runs (``runs/<name>/``), ``sweep.json`` and the report go."""

    def __post_init__(self) -> None:
        if isinstance(self.methods, str):
            self.methods = [m for m in self.methods.replace(" ", "").split(",") if m]
        if isinstance(self.tasks, str):
            self.tasks = [t for t in self.tasks.replace(" ", "").split(",") if t]
        if not self.methods:
            raise SpecError("methods: empty")
        for method in self.methods:
            try:
                base_method(method)
            except SpecError as exc:
                raise SpecError(f"methods: {exc}") from None
        if len(set(self.methods)) != len(self.methods):
            raise SpecError(f"methods: {self.methods} repeats a method")
        if not self.tasks:
            raise SpecError("tasks: empty")
        resolve_tasks(self.tasks)  # fails early on an unknown task
        self.seeds = parse_seeds(self.seeds)
        if isinstance(self.steps, str) and self.steps != "paper":
            try:
                self.steps = int(float(self.steps))
            except ValueError:
                raise SpecError(f"steps: expected an int or 'paper', got {self.steps!r}") from None
        if isinstance(self.steps, bool) or (isinstance(self.steps, int) and self.steps < 1):
            raise SpecError(f"steps: expected a positive int or 'paper', got {self.steps!r}")
        if self.eval_every is not None and int(self.eval_every) < 1:
            raise SpecError(f"eval_every: expected a positive int, got {self.eval_every!r}")
        if int(self.eval_episodes) < 1 or int(self.jobs) < 1:
            raise SpecError(
                f"eval_episodes and jobs must be >= 1, got {self.eval_episodes}, {self.jobs}"
            )
        if self.extra_args is None:  # an empty ``extra_args:`` in YAML
            self.extra_args = {}
        if not isinstance(self.extra_args, Mapping):
            raise SpecError("extra_args: expected a mapping method -> flags")
        extra = {}
        for method, value in self.extra_args.items():
            try:
                base_method(method)
            except SpecError as exc:
                raise SpecError(f"extra_args: {exc}") from None
            extra[method] = _split_args(method, value)
        self.extra_args = extra

    def budget(self, task: TaskSpec) -> int:
        """Interactions for one run of ``task``."""
        return paper_budget(task) if self.steps == "paper" else int(self.steps)

    def plan(self) -> list[PlannedRun]:
        """Every run of the sweep: method-major, then task, then seed."""
        runs_dir = Path(self.sweep_dir) / "runs"
        runs = []
        for method in self.methods:
            base = base_method(method)
            extra = self.extra_args.get(base, ())
            if method != base:
                extra += self.extra_args.get(method, ())
            for task in resolve_tasks(self.tasks):
                # whole episodes, where every learner can evaluate (module docstring)
                budget = whole_episodes(self.budget(task), task)
                eval_every = (
                    whole_episodes(int(self.eval_every), task)
                    if self.eval_every
                    else task.horizon * max(1, math.ceil(budget / EVALS_PER_RUN / task.horizon))
                )
                for seed in self.seeds:
                    runs.append(
                        PlannedRun(
                            method=method,
                            task=task.id,
                            seed=seed,
                            budget=budget,
                            eval_every=int(eval_every),
                            eval_episodes=int(self.eval_episodes),
                            extra=extra,
                            runs_dir=runs_dir,
                        )
                    )
        return runs

    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["extra_args"] = {k: list(v) for k, v in self.extra_args.items()}
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "spec") -> SweepSpec:
        """A spec from a mapping; an unknown key is an error naming ``source``."""
        if not isinstance(data, Mapping):
            kind = type(data).__name__
            raise SpecError(f"{source}: expected a mapping of spec fields, got {kind}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SpecError(f"{source}: unknown fields {unknown} (known: {sorted(known)})")
        try:
            return cls(**data)
        except SpecError as exc:
            raise SpecError(f"{source}: {exc}") from None

    @classmethod
    def from_file(cls, path: str | Path, **overrides: Any) -> SweepSpec:
        """Load a ``.yaml``/``.yml`` or ``.json`` spec; ``overrides`` that are not None win.

        Without a ``sweep_dir`` in the file, the sweep goes to ``sweeps/<file stem>``.
        """
        path = Path(path)
        if path.suffix not in (".yaml", ".yml", ".json"):
            raise SpecError(f"{path}: a sweep spec ends in .yaml, .yml or .json")
        try:
            text = path.read_text()
        except OSError as exc:
            raise SpecError(f"cannot read sweep spec {path}: {exc}") from exc
        if path.suffix in (".yaml", ".yml"):
            yaml = require("yaml", "harness", f"{path} (a YAML sweep spec)")
            try:
                data = yaml.safe_load(text) or {}
            except yaml.YAMLError as exc:
                raise SpecError(f"{path} is not valid YAML: {exc}") from None
        else:
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                raise SpecError(f"{path} is not valid JSON: {exc}") from None
        if not isinstance(data, Mapping):
            kind = type(data).__name__
            raise SpecError(f"{path}: expected a mapping of spec fields, got {kind}")
        chosen = {k: v for k, v in overrides.items() if v is not None}
        merged = {"sweep_dir": f"sweeps/{path.stem}", **data, **chosen}
        return cls.from_dict(merged, source=str(path))
