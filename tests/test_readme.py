"""Every code block of ``README.md`` runs as written, from a folder outside the checkout.

Each fenced ``python`` block runs on its own in a fresh interpreter (a block copied into a
notebook has only its own imports); each ``bash`` block runs command by command, in order, in
a fresh folder. The ``stagegym``, ``demo3-train``, ``demo3-eval`` and ``python`` on ``PATH``
are the running interpreter's. A command that trains for minutes runs with a tiny budget and a
few commands not at all: :data:`BUDGET` holds both, keyed by the command as the README writes
it (comments dropped, whitespace collapsed), and a key that no longer matches a README command
fails. A block that names a simulator's task carries that simulator's marker; one that uses a
simulator or trains is ``slow``.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from stagegym.specs import TASKS

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

#: README command -> what the suite runs instead (None: nothing, for the reason beside it)
BUDGET: dict[str, str | None] = {
    # the clone's own set-up: system packages, .venv, then a 10-minute run / the whole suite
    "make run": None,
    "make test": None,
    # installs packages
    "pip install stagegym": None,
    "pip install 'stagegym[metaworld]'": None,
    "pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu": None,
    "pip install 'stagegym[agent]'": None,
    # making a ManiSkill env for its spaces is 10 s; the quick start makes one already
    "stagegym info StageGym/StackCube-v0": "stagegym info StageGym/StackCube-v0 --no-spaces",
    "stagegym demos generate StageGym/MetaWorldPickPlace-v0 -n 5 --out pickplace.hdf5": (
        "stagegym demos generate StageGym/MetaWorldPickPlace-v0 -n 1 --out pickplace.hdf5"
    ),
    # every expert of every simulator, 50 episodes each: an hour
    "stagegym demos generate all -n 50 --report": None,
    # rewrites the shipped files of the package it runs from
    "stagegym demos ship": None,
    "stagegym reward quality ToyPickPlace": (
        "stagegym reward quality ToyPickPlace --episodes 2 --train-episodes 2 --updates 20"
    ),
    "stagegym reward quality ToyPickPlace --untrained --json quality.json": (
        "stagegym reward quality ToyPickPlace --untrained --json quality.json --episodes 2"
    ),
    # one evaluation instead of three (the packaging test runs the 300 steps from the wheel)
    "stagegym train demo3 --task ToyPickPlace --preset smoke --steps 300": (
        "stagegym train demo3 --task ToyPickPlace --preset smoke --steps 100"
    ),
    "demo3-eval runs/ToyPickPlace-demo3-s1 --episodes 20 --video eval.mp4": (
        "demo3-eval runs/ToyPickPlace-demo3-s1 --episodes 1 --video eval.mp4"
    ),
    "stagegym reward quality ToyPickPlace --run runs/ToyPickPlace-demo3-s1 --planner-episodes 10": (
        "stagegym reward quality ToyPickPlace --run runs/ToyPickPlace-demo3-s1 --episodes 1 "
        "--planner-episodes 1"
    ),
    # the cpu preset's 4,000 BC steps alone take minutes; the smoke run above is its pipeline
    "stagegym train demo3 --task ToyPickPlace --preset cpu --steps 6000 --run-name cpu": None,
    "python -m demo3_agent.train --task ToyStack --preset cpu --steps 10000": None,
    "stagegym train sac+reward --task MetaWorldAssembly --seed 1 --steps 500000 --image-size 64": (
        "stagegym train sac+reward --task MetaWorldAssembly --seed 1 --steps 200 --obs state "
        "--eval-every 200 --eval-episodes 1"
    ),
    # one short SAC run (DEMO3's trainer is run above), then the report
    "stagegym harness run --methods demo3,sac --tasks ToyPickPlace --seeds 1-2 --steps 2000 "
    "--extra 'demo3=--preset cpu' --extra 'sac=--obs state' --sweep-dir runs/toy --report": (
        "stagegym harness run --methods sac --tasks ToyPickPlace --seeds 1 --steps 100 "
        "--extra sac='--obs state --learning-starts 50' --eval-every 100 --eval-episodes 1 "
        "--sweep-dir runs/toy --report --no-progress"
    ),
}
#: run-forms that make a block slow (beside any simulator's task)
_SLOW = re.compile(r"\btrain\b|harness run(?!.*--dry-run)|reward quality|demo3-eval")
_MARKERS = {"maniskill": "maniskill", "metaworld": "metaworld", "robosuite": "robosuite",
            "robotics": "robotics"}  # fmt: skip


@dataclass
class Block:
    kind: str  # "python" or "bash"
    section: str
    line: int
    text: str

    @property
    def id(self) -> str:
        slug = re.sub(r"[^a-z0-9]+", "-", self.section.lower()).strip("-")[:40]
        return f"{self.kind}-{slug}-L{self.line}"


def readme_blocks() -> list[Block]:
    blocks, section, fence = [], "", None
    for number, line in enumerate(README.read_text().splitlines(), 1):
        if fence is None:
            if line.startswith("## "):
                section = line[3:]
            match = re.fullmatch(r"```(\w+)", line)
            if match:
                fence = Block(match.group(1), section, number + 1, "")
        elif line.startswith("```"):
            blocks.append(fence)
            fence = None
        else:
            fence.text += line + "\n"
    return blocks


def commands(block: Block) -> list[str]:
    """The block's commands: continuation lines joined, comment lines dropped."""
    joined = re.sub(r"\\\n\s*", " ", block.text)
    return [
        line.strip() for line in joined.splitlines() if line.strip() and not line.startswith("#")
    ]


def normalise(command: str) -> str:
    return shlex.join(shlex.split(command, comments=True))


def to_run(block: Block) -> list[str]:
    """The commands the test runs for ``block``, :data:`BUDGET` applied."""
    runs = []
    for command in commands(block):
        key = normalise(command)
        if key not in BUDGET:
            runs.append(command)
        elif BUDGET[key] is not None:
            runs.append(BUDGET[key])
    return runs


def _marks(block: Block) -> list[pytest.MarkDecorator]:
    text = block.text if block.kind == "python" else "\n".join(to_run(block))
    marks = set()
    for spec in TASKS.values():
        if spec.backend in _MARKERS and re.search(rf"\b{spec.name}\b", text):
            marks.add(_MARKERS[spec.backend])
    slow = bool(marks) or bool(_SLOW.search(text))
    return [getattr(pytest.mark, m) for m in sorted(marks)] + ([pytest.mark.slow] if slow else [])


def _params(kind: str) -> list:
    return [pytest.param(b, id=b.id, marks=_marks(b)) for b in readme_blocks() if b.kind == kind]


@pytest.fixture(scope="module")
def shell_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """``PATH`` with this interpreter's ``python`` and console scripts first; the checkout's
    code importable (as an editable install would make it); one demo cache per worker."""
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    bin_dir = tmp_path_factory.mktemp("bin")
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    (bin_dir / "python").write_text(f'#!/bin/sh\nexec {sys.executable} "$@"\n')
    for name, target in scripts.items():
        module, function = target.split(":")
        code = f"import sys; from {module} import {function}; sys.argv[0] = {name!r}; "
        code += f"sys.exit({function}())"
        (bin_dir / name).write_text(f'#!/bin/sh\nexec {sys.executable} -c "{code}" "$@"\n')
    for path in bin_dir.iterdir():
        path.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k != "STAGEGYM_DATASETS"}
    env.update(
        PATH=f"{bin_dir}{os.pathsep}{env.get('PATH', '')}",
        PYTHONPATH=str(ROOT),
        STAGEGYM_CACHE=str(tmp_path_factory.mktemp("cache")),
        OMP_NUM_THREADS="1",
        MPLBACKEND="Agg",
    )
    return env


def _run(args: list[str], folder: Path, env: dict[str, str], what: str) -> None:
    proc = subprocess.run(args, cwd=folder, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, (
        f"README {what} exited with {proc.returncode}:\n{proc.stdout[-2000:]}\n"
        f"{proc.stderr[-3000:]}"
    )


def test_the_readme_has_both_kinds_of_block():
    kinds = {b.kind for b in readme_blocks()}
    assert {"python", "bash"} <= kinds, kinds
    assert all(b.kind in ("python", "bash") for b in readme_blocks()), "a block no test runs"


def test_every_budget_entry_is_a_readme_command():
    written = {normalise(c) for b in readme_blocks() if b.kind == "bash" for c in commands(b)}
    stale = sorted(set(BUDGET) - written)
    assert not stale, f"BUDGET names commands the README no longer has: {stale}"


def test_no_readme_command_depends_on_the_checkout():
    # paths into the clone work only from its root; shipped files are reached by task id
    for block in readme_blocks():
        for command in to_run(block) if block.kind == "bash" else []:
            assert not re.search(r"(^|\s)(stagegym|benchmarks|tests)/", command), command


@pytest.mark.parametrize("block", _params("python"))
def test_python_block_runs(block: Block, shell_env: dict[str, str], tmp_path: Path):
    script = tmp_path / "block.py"
    script.write_text(block.text)
    _run([sys.executable, str(script)], tmp_path, shell_env, f"python block at line {block.line}")


@pytest.mark.parametrize("block", _params("bash"))
def test_bash_block_runs(block: Block, shell_env: dict[str, str], tmp_path: Path):
    for command in to_run(block):
        _run(["bash", "-c", command], tmp_path, shell_env, f"command {command!r}")
