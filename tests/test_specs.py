"""The task table and the registry."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import pytest

import stagegym
from stagegym.errors import UnknownTaskError
from stagegym.specs import TASKS, get_spec, suggest_ids

PAPER_DEMOS = {
    "PegInsertion": 100, "PickPlace": 100, "StackCube": 25, "PokeCube": 5, "LiftPegUpright": 5,
    "HumanoidPlaceApple": 5, "HumanoidTransportBox": 5, "MetaWorldAssembly": 5,
    "MetaWorldPegInsertSide": 5, "MetaWorldStickPush": 5, "MetaWorldStickPull": 5,
    "MetaWorldPickPlace": 5, "RobosuiteLift": 5, "RobosuiteDoor": 10,
    "RobosuitePickPlaceCan": 10, "RobosuiteStack": 20,
}  # fmt: skip


def test_all_paper_tasks_registered() -> None:
    ids = [i for i in gym.registry if i.startswith("StageGym/")]
    assert len(ids) >= 17
    for name, demos in PAPER_DEMOS.items():
        spec = get_spec(name)
        assert spec.id == f"StageGym/{name}-v0" and spec.id in gym.registry
        assert spec.paper_demos == demos and spec.in_paper
    assert sum(s.in_paper for s in TASKS.values()) == 16


@pytest.mark.parametrize("spec", list(TASKS.values()), ids=lambda s: s.name)
def test_spec_fields_follow_the_contract(spec: stagegym.TaskSpec) -> None:
    assert spec.stage_names[-1] == "success" and len(set(spec.stage_names)) == spec.num_stages
    # FrankaKitchen's four subtasks need its own 280-step limit (see its docstring); the
    # built-in ToyStack is the longer-horizon toy
    assert spec.horizon == {"FrankaKitchen": 280, "ToyStack": 150}.get(spec.name, 100)
    expected = {
        "maniskill": (3, 128, 2),
        "metaworld": (2, 224, 2),
        "robosuite": (1, 128, 1),
        "builtin": (3 if spec.name == "ToyStack" else 2, 64, 2),
        "robotics": (4 if spec.name == "FrankaKitchen" else 3, 128, 1),
    }[spec.backend]
    assert (spec.num_stages, spec.image_size, spec.action_repeat) == expected
    dims = {"maniskill": 25 if "Humanoid" in spec.name else 7, "metaworld": 4, "robosuite": 7,
            "robotics": 9 if spec.name == "FrankaKitchen" else 4}  # fmt: skip
    assert spec.action_dim == dims.get(spec.backend, 3)
    assert spec.entry_point.startswith("stagegym.envs.")


def test_import_registers_without_importing_simulators() -> None:
    code = (
        "import sys, gymnasium as gym, stagegym; "
        "assert sum(i.startswith('StageGym/') for i in gym.registry) >= 17; "
        "heavy = [m for m in ('mani_skill', 'sapien', 'metaworld', 'robosuite', 'mujoco', 'torch',"
        " 'gymnasium_robotics')"
        " if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_unknown_id_suggests_the_closest() -> None:
    with pytest.raises(gym.error.NameNotFound, match="PegInsertion"):
        gym.make("StageGym/PegInsertoin-v0")
    with pytest.raises(UnknownTaskError, match=r"StageGym/PegInsertion-v0"):
        stagegym.make("StageGym/PegInsertoin-v0")
    with pytest.raises(UnknownTaskError, match=r"StageGym/PegInsertion-v0"):
        get_spec("PegInsertoin")
    assert suggest_ids("stackcub")[0] == "StageGym/StackCube-v0"


def test_prefixed_and_bare_names() -> None:
    assert get_spec("stagegym:StageGym/PickPlace-v0") is get_spec("PickPlace")
    env = gym.make("stagegym:StageGym/ToyPickPlace-v0")
    assert env.unwrapped.num_stages == 2
    env.close()


def test_cli_list_and_info(capsys: pytest.CaptureFixture[str]) -> None:
    from stagegym.cli import main

    assert main(["list", "--width", "250"]) == 0
    out = capsys.readouterr().out
    assert all(spec.id in out for spec in TASKS.values())
    assert main(["info", "PegInsertion", "--width", "200", "--no-spaces"]) == 0
    out = capsys.readouterr().out
    assert "peg_grasped" in out and "Stages" in out and "observation_space" not in out


def test_cli_info_prints_spaces_and_a_readable_docstring(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from stagegym.cli import main

    assert main(["info", "ToyPickPlace", "--width", "80"]) == 0  # spaces by default
    out = capsys.readouterr().out
    assert "observation_space: Dict(" in out and "action_space: Box(" in out
    assert main(["info", "PegInsertion", "--width", "72", "--no-spaces"]) == 0
    out = capsys.readouterr().out
    assert "**" not in out and "`" not in out  # no raw markup
    lines = out.splitlines()
    assert max(len(line) for line in lines) <= 72
    for heading in ("Task Description", "Randomizations", "Success Conditions", "Stages"):
        i = lines.index(heading)  # a heading on a line of its own, after a blank line
        assert lines[i - 1] == "" and lines[i + 1]
    # paragraphs kept: the refilled text holds the docstring's first sentence whole
    first = "Insert a peg sideways into a box's hole (ManiSkill PegInsertionSide-v1, Panda)."
    assert first in " ".join(out.split())


def test_cli_piped_list_keeps_whole_ids_and_bad_ids_exit_2() -> None:
    import subprocess
    import sys

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "stagegym", *args], capture_output=True, text=True, timeout=120
        )

    listed = run("list")  # stdout is a pipe here, as under `| grep` or at 80 columns
    assert listed.returncode == 0
    rows = [line.split("\t") for line in listed.stdout.splitlines()]
    assert rows[0][0] == "id" and {row[0] for row in rows[1:]} == set(TASKS)
    assert run("--version").stdout.startswith("stagegym ")
    for command in ("info", "rollout"):
        bad = run(command, "PegInsertoin")
        assert bad.returncode == 2 and "Traceback" not in bad.stderr, bad.stderr
        assert bad.stderr.startswith("error: Unknown StageGym task 'PegInsertoin'")
        assert "StageGym/PegInsertion-v0" in bad.stderr
