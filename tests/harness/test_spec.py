"""Sweep specs from YAML/JSON and flags, budgets, task selection, dry-run commands."""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from stagegym.cli import main
from stagegym.errors import SpecError
from stagegym.evaluation import write_results
from stagegym.harness.methods import METHODS, Method, get_method, register_method
from stagegym.harness.runner import run_sweep
from stagegym.harness.spec import SweepSpec, base_method, paper_budget, resolve_tasks
from stagegym.specs import TASKS, get_spec

YAML = """
methods: [tdmpc2, sac+reward]
tasks: [ToyPickPlace, StageGym/RobosuiteLift-v0]
seeds: 1-3
steps: paper
eval_episodes: 5
extra_args:
  tdmpc2: --obs state --model-size 1M
  sac+reward: [--obs, state]
jobs: 2
"""


def test_yaml_and_json_specs_load_the_same(tmp_path) -> None:
    (tmp_path / "toy.yaml").write_text(YAML)
    spec = SweepSpec.from_file(tmp_path / "toy.yaml")
    assert spec.methods == ["tdmpc2", "sac+reward"] and spec.seeds == [1, 2, 3]
    assert spec.extra_args == {"tdmpc2": ("--obs", "state", "--model-size", "1M"),
                               "sac+reward": ("--obs", "state")}  # fmt: skip
    assert spec.sweep_dir == "sweeps/toy" and spec.jobs == 2
    (tmp_path / "toy.json").write_text(json.dumps(spec.to_dict()))
    assert SweepSpec.from_file(tmp_path / "toy.json") == spec
    assert SweepSpec.from_file(tmp_path / "toy.yaml", seeds="4", jobs=None).seeds == [4]
    (tmp_path / "bare.yml").write_text("methods: [ppo]\ntasks: builtin\nextra_args:\n")
    bare = SweepSpec.from_file(tmp_path / "bare.yml")
    assert (bare.tasks, bare.extra_args, bare.steps) == (["builtin"], {}, "paper")


def test_bad_specs_name_the_problem(tmp_path) -> None:
    (tmp_path / "bad.yaml").write_text("methods: [sac]\nseed: 3\n")
    with pytest.raises(SpecError, match=r"bad.yaml: unknown fields \['seed'\]"):
        SweepSpec.from_file(tmp_path / "bad.yaml")
    with pytest.raises(SpecError, match=r"unknown method 'sacc'.*'sac'"):
        SweepSpec(methods=["sacc"])
    with pytest.raises(SpecError, match="PickPlac"):
        SweepSpec(tasks=["PickPlac"])
    with pytest.raises(SpecError, match="steps"):
        SweepSpec(steps="lots")
    with pytest.raises(SpecError, match="repeats"):
        SweepSpec(seeds="1,1")
    with pytest.raises(SpecError, match=r"\.yaml, \.yml or \.json"):
        SweepSpec.from_file(tmp_path / "spec.toml")


def test_paper_budgets_per_backend() -> None:
    budgets = {s.name: SweepSpec(tasks=[s.name]).budget(s) for s in TASKS.values()}
    assert budgets["PegInsertion"] == budgets["LiftPegUpright"] == 500_000
    assert budgets["HumanoidPlaceApple"] == budgets["HumanoidTransportBox"] == 100_000
    assert {budgets[n] for n in budgets if n.startswith("MetaWorld")} == {500_000}
    assert {budgets[n] for n in budgets if n.startswith("Robosuite")} == {100_000}
    assert budgets["ToyPickPlace"] == paper_budget(get_spec("ToyPickPlace")) <= 20_000
    assert budgets["ToyStack"] == budgets["ToyPickPlace"]
    assert SweepSpec(steps="300").budget(get_spec("PickPlace")) == 300
    runs = SweepSpec(methods=["demo3"], tasks=["PickPlace"], seeds=[1]).plan()
    assert runs[0].eval_every == 25_000  # 20 evaluations per run


def test_the_plan_evaluates_every_method_at_whole_episodes() -> None:
    spec = SweepSpec(methods=["demo3", "sac", "ppo"], tasks=["ToyPickPlace", "ToyStack"],
                     seeds=[1], steps=10_000, eval_every=250)  # fmt: skip
    plan = {(r.method, get_spec(r.task).name): (r.budget, r.eval_every) for r in spec.plan()}
    for method in ("demo3", "sac", "ppo"):  # 100- and 150-step episodes
        assert plan[method, "ToyPickPlace"] == (10_000, 300)
        assert plan[method, "ToyStack"] == (10_050, 300)
    kitchen = SweepSpec(methods=["sac"], tasks=["FrankaKitchen"], seeds=[1]).plan()[0]
    assert (kitchen.budget, kitchen.eval_every) == (100_240, 5_040)  # 280-step episodes


def test_task_selectors() -> None:
    assert len(resolve_tasks(["all"])) == 16
    metaworld = [s.name for s in resolve_tasks(["metaworld"])]
    assert metaworld[:2] == ["MetaWorldAssembly", "MetaWorldPegInsertSide"]
    assert len(resolve_tasks(["maniskill", "PickPlace"])) == 7
    assert [s.name for s in resolve_tasks(["builtin"])] == ["ToyPickPlace", "ToyStack"]


def _dry(tmp_path, capsys, *flags: str) -> list[list[str]]:
    assert main(["harness", "run", "--sweep-dir", str(tmp_path), "--dry-run", *flags]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    return [shlex.split(line) if not line.startswith("#") else [line] for line in lines]


def test_dry_run_prints_every_command(tmp_path, capsys) -> None:
    commands = _dry(tmp_path, capsys, "--methods", "demo3,ppo+reward", "--tasks", "ToyPickPlace",
                    "--seeds", "1,2", "--steps", "400", "--eval-every", "200",
                    "--extra", "demo3=--obs state")  # fmt: skip
    assert len(commands) == 4
    demo3 = commands[0]
    assert demo3[:5] == [sys.executable, "-m", "demo3_agent.train", "--mode", "demo3"]
    flags = dict(zip(demo3[5:-3:2], demo3[6:-3:2], strict=True))
    assert flags == {"--task": "StageGym/ToyPickPlace-v0", "--seed": "1", "--steps": "400",
                     "--run-dir": str(tmp_path / "runs"), "--run-name": "ToyPickPlace-demo3-s1",
                     "--eval-every": "200", "--eval-episodes": "10"}  # fmt: skip
    assert demo3[-3:] == ["--no-progress", "--obs", "state"]
    ppo = commands[3]
    assert ppo[2:7] == ["stagegym.baselines.train", "--algo", "ppo", "--learned-reward", "true"]
    assert "ToyPickPlace-ppo_reward-s2" in ppo and "--resume" not in ppo
    assert not (tmp_path / "runs").exists()  # a dry run writes nothing


def test_dry_run_resumes_existing_and_skips_complete(tmp_path, capsys) -> None:
    base = {"task": "StageGym/ToyPickPlace-v0", "method": "sac", "budget": 400, "curve": []}
    write_results(tmp_path / "runs/ToyPickPlace-sac-s1", {**base, "seed": 1, "steps": 400,
                                                         "complete": True})  # fmt: skip
    write_results(tmp_path / "runs/ToyPickPlace-sac-s2", {**base, "seed": 2, "steps": 200,
                                                         "complete": False})  # fmt: skip
    (tmp_path / "runs/ToyPickPlace-sac-s3").mkdir()
    commands = _dry(tmp_path, capsys, "--methods", "sac", "--tasks", "ToyPickPlace",
                    "--seeds", "1-4", "--steps", "400")  # fmt: skip
    assert commands[0][0].startswith("# skip ToyPickPlace-sac-s1: complete at 400")
    assert commands[1][-1] == "--resume" and commands[2][-1] == "--resume"
    assert commands[3][-1] == "--no-progress"
    # a raised budget resumes the complete run as well
    commands = _dry(tmp_path, capsys, "--methods", "sac", "--tasks", "ToyPickPlace",
                    "--seeds", "1", "--steps", "800")  # fmt: skip
    assert commands[0][-1] == "--resume" and "800" in commands[0]


def test_cli_errors_are_one_line(tmp_path, capsys) -> None:
    assert main(["harness", "run", "--methods", "sac", "--sweep-dir", str(tmp_path)]) == 2
    assert "needs --spec FILE, or at least --methods and --tasks" in capsys.readouterr().err
    assert main(["harness", "run", "--methods", "sac", "--tasks", "Nope", "--dry-run"]) == 2
    assert "Unknown StageGym task 'Nope'" in capsys.readouterr().err
    assert main(["harness", "report", str(tmp_path / "missing")]) == 2
    assert "no sweep folder" in capsys.readouterr().err


def test_a_failed_run_is_reported_and_the_others_go_on(tmp_path, capsys) -> None:
    register_method(Method("broken", "test", "stagegym_no_such_module", (), "fails at once"))
    try:
        spec = SweepSpec(methods=["broken"], tasks=["ToyPickPlace"], seeds=[1, 2], steps=100,
                         sweep_dir=str(tmp_path), jobs=2)  # fmt: skip
        outcomes = run_sweep(spec, progress=False)
    finally:
        del METHODS["broken"]
    assert [o.status for o in outcomes] == ["failed", "failed"]
    assert all(o.returncode == 1 and "No module named" in o.log_tail for o in outcomes)
    assert "failed with exit code 1" in capsys.readouterr().err
    log = (tmp_path / "runs/ToyPickPlace-broken-s2/log.txt").read_text()
    assert log.count("=== ") == 1 and "stagegym_no_such_module" in log
    assert json.loads((tmp_path / "sweep.json").read_text())["seeds"] == [1, 2]


def test_methods_command_lists_every_method(capsys) -> None:
    assert main(["harness", "methods", "--width", "300"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in METHODS)
    assert get_method("modem").fixed_args == ("--mode", "modem")


def test_sb3_methods_are_named_as_their_runs_name_themselves() -> None:
    """Each SB3 method's fixed flags make a BaselineConfig whose ``method`` is its name."""
    from stagegym.baselines.config import BaselineConfig
    from stagegym.dataclass_cli import parse_config, training_parser

    parser = training_parser("train", "", BaselineConfig)
    names = [m.name for m in METHODS.values() if m.family == "sb3"]
    assert "sac+demos" in names
    for name in names:
        cfg, _ = parse_config(parser, BaselineConfig, [*get_method(name).fixed_args])
        assert cfg.method == name
    assert get_method("sac+demos").fixed_args == (
        "--algo", "sac", "--learned-reward", "false", "--demos-in-buffer", "true")  # fmt: skip
    assert "RLPD" in get_method("sac+demos").description


def test_import_stays_light() -> None:
    code = ("import sys, stagegym.harness, stagegym.harness.cli; "
            "print(sorted(m for m in ('ray', 'scipy', 'matplotlib', 'torch', 'yaml', "
            "'demo3_agent') if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_missing_ray_names_the_extra(tmp_path, monkeypatch) -> None:
    from stagegym.errors import HarnessError

    monkeypatch.setitem(sys.modules, "ray", None)  # what an install without Ray sees
    spec = SweepSpec(methods=["sac"], tasks=["ToyPickPlace"], seeds=[1], steps=100,
                     sweep_dir=str(tmp_path))  # fmt: skip
    with pytest.raises(HarnessError, match=r"pip install 'stagegym\[cluster\]'"):
        run_sweep(spec, backend="ray", progress=False)


@pytest.mark.parametrize(
    "path",
    sorted((Path(__file__).parents[2] / "benchmarks" / "sweeps").glob("*.yaml")),
    ids=lambda p: p.name,
)
def test_committed_sweep_specs_build_valid_configs(path: Path) -> None:
    """Every committed spec's flags make a config its learner accepts (a typo in a flag
    would otherwise surface hours into a sweep)."""
    from demo3_agent.config import Demo3Config
    from demo3_agent.train import build_parser as demo3_parser
    from stagegym.baselines.config import BaselineConfig
    from stagegym.baselines.train import build_parser as sb3_parser
    from stagegym.dataclass_cli import parse_config
    from stagegym.harness.methods import get_method

    spec = SweepSpec.from_file(path)
    # one planned run per method (a variant's flags are its base method's, then its own)
    for run in {run.method: run for run in spec.plan()}.values():
        name = base_method(run.method)
        method = get_method(name)
        argv = [*method.fixed_args, "--task", "ToyPickPlace", *run.extra]
        if method.family == "demo3":
            cfg, _ = parse_config(demo3_parser(), Demo3Config, argv)
            assert cfg.mode == name
        else:
            cfg, _ = parse_config(sb3_parser(), BaselineConfig, argv)
            assert cfg.method == name


def test_method_variants_run_beside_their_base_method(tmp_path, capsys) -> None:
    extra = {"demo3": "--obs state", "demo3@anneal5k": "--anneal-steps 5000"}
    spec = SweepSpec(methods=["demo3", "demo3@anneal5k"], tasks=["ToyPickPlace"], seeds=[1],
                     steps=400, sweep_dir=str(tmp_path), extra_args=extra)  # fmt: skip
    base, variant = spec.plan()
    assert (base.name, variant.name) == ("ToyPickPlace-demo3-s1", "ToyPickPlace-demo3_anneal5k-s1")
    assert base.extra == ("--obs", "state")
    assert variant.extra == ("--obs", "state", "--anneal-steps", "5000")  # the variant's last
    command = variant.command(resume=False)
    assert command[2] == "demo3_agent.train" and "ToyPickPlace-demo3_anneal5k-s1" in command
    for bad, match in [("demo3@", "variant label"), ("demo3@a/b", "variant label"),
                       ("demo4@x", "unknown method 'demo4'")]:  # fmt: skip
        with pytest.raises(SpecError, match=match):
            SweepSpec(methods=[bad])
    with pytest.raises(SpecError, match="repeats a method"):
        SweepSpec(methods=["sac", "sac"])
    with pytest.raises(SpecError, match=r"extra_args.*unknown method"):
        SweepSpec(methods=["sac"], extra_args={"sacc@x": "--obs state"})
