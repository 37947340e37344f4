"""Real sweeps: TD-MPC2 (DEMO3's cheapest mode, no demos) on the toy task, 2 seeds, locally
(run, rerun = skip, raised budget = resume, report) and through a local Ray."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from stagegym.cli import main
from stagegym.evaluation import read_results
from stagegym.harness.report import summarize
from stagegym.harness.runner import run_sweep
from stagegym.harness.spec import SweepSpec

# a world model small enough for ~3 CPU-seconds per 100 steps beside the ~3 s of imports
TINY = ("--obs state --model-size 1M --latent-dim 32 --mlp-dim 64 --enc-dim 32 --num-q 2 "
        "--batch-size 32 --num-samples 32 --num-elites 8 --num-pi-trajs 4 --iterations 1 "
        "--horizon 3 --seed-steps 50 --device cpu --save-video false")  # fmt: skip


def _run(sweep, steps: int, *extra: str) -> int:
    return main(["harness", "run", "--methods", "tdmpc2", "--tasks", "ToyPickPlace",
                 "--seeds", "1,2", "--steps", str(steps), "--eval-every", "100",
                 "--eval-episodes", "1", "--jobs", "2", "--sweep-dir", str(sweep),
                 "--extra", f"tdmpc2={TINY}", "--no-progress", *extra])  # fmt: skip


def test_local_sweep_skips_resumes_and_reports(tmp_path, capsys) -> None:
    runs = [tmp_path / "runs" / f"ToyPickPlace-tdmpc2-s{seed}" for seed in (1, 2)]
    assert _run(tmp_path, 100) == 0
    assert "2 trained, 0 skipped" in capsys.readouterr().out
    for seed, run in enumerate(runs, 1):
        results = read_results(run)
        assert (results["seed"], results["steps"], results["complete"]) == (seed, 100, True)
        assert json.loads((run / "harness.json").read_text())["method"] == "tdmpc2"
    assert _run(tmp_path, 100) == 0  # nothing left to do
    assert "0 trained, 2 skipped" in capsys.readouterr().out
    assert (runs[0] / "log.txt").read_text().count("=== ") == 1

    assert _run(tmp_path, 200, "--report") == 0  # a raised budget resumes both
    out = capsys.readouterr().out
    assert "2 trained, 0 skipped" in out and "sweep summary" in out
    for run in runs:
        results = read_results(run)
        assert results["steps"] == 200 and [p["step"] for p in results["curve"]] == [100, 200]
        log = (run / "log.txt").read_text()
        assert log.count("=== ") == 2 and log.splitlines()[-1].startswith("results in")
        assert "--resume" in log.split("=== ")[-1].splitlines()[0]
    rows = summarize(tmp_path).rows
    assert [(r.method, r.step, r.seeds, r.seeds_complete, r.seeds_total) for r in rows] == [
        ("tdmpc2", 100, 2, 2, 2), ("tdmpc2", 200, 2, 2, 2)]  # fmt: skip
    assert rows[-1].ci_method == "bootstrap over seeds" and rows[-1].hours_per_100k > 0
    assert (tmp_path / "summary.csv").exists() and (tmp_path / "success_ToyPickPlace.png").exists()


@pytest.mark.slow
def test_ray_sweep(tmp_path) -> None:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        spec = SweepSpec(methods=["tdmpc2"], tasks=["ToyPickPlace"], seeds=[1, 2], steps=100,
                         eval_every=100, eval_episodes=1, extra_args={"tdmpc2": TINY},
                         sweep_dir=str(tmp_path))  # fmt: skip
        outcomes = run_sweep(spec, backend="ray", progress=False)
        assert [o.status for o in outcomes] == ["done", "done"], [o.log_tail for o in outcomes]
        assert [o.status for o in run_sweep(spec, backend="ray", progress=False)] == [
            "skipped", "skipped"]  # fmt: skip
    finally:
        ray.shutdown()
    assert [read_results(o.run.path)["steps"] for o in outcomes] == [100, 100]
    assert summarize(tmp_path).final_rows[0].seeds == 2


def test_local_sweep_runs_an_sb3_baseline(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    flags = "--obs state --learning-starts 100 --save-video false"
    spec = SweepSpec(methods=["sac+reward"], tasks=["ToyPickPlace"], seeds=[1], steps=200,
                     eval_every=100, eval_episodes=2, extra_args={"sac+reward": flags},
                     sweep_dir=str(tmp_path))  # fmt: skip
    (outcome,) = run_sweep(spec, progress=False)
    assert outcome.status == "done", outcome.log_tail
    assert read_results(outcome.run.path)["complete"]
    (row,) = summarize(tmp_path).final_rows
    assert (row.method, row.step, row.seeds, row.ci_method) == (
        "sac+reward", 200, 1, "Wilson over episodes")  # fmt: skip


@pytest.mark.slow
def test_every_method_evaluates_at_the_same_steps(tmp_path) -> None:
    # 250 and 150 are not whole 100-step episodes: DEMO3's learners evaluate at episode ends,
    # SB3 at the step itself; the plan rounds both up (300 and 200) so the curves line up
    pytest.importorskip("stable_baselines3")
    sac = "--obs state --learning-starts 100 --batch-size 32 --save-video false --device cpu"
    spec = SweepSpec(methods=["tdmpc2", "sac"], tasks=["ToyPickPlace"], seeds=[1], steps=250,
                     eval_every=150, eval_episodes=1, extra_args={"tdmpc2": TINY, "sac": sac},
                     sweep_dir=str(tmp_path))  # fmt: skip
    assert {(r.budget, r.eval_every) for r in spec.plan()} == {(300, 200)}
    outcomes = run_sweep(spec, progress=False)
    assert [o.status for o in outcomes] == ["done", "done"], [o.log_tail for o in outcomes]
    curves = {o.run.method: [p["step"] for p in read_results(o.run.path)["curve"]]
              for o in outcomes}  # fmt: skip
    assert curves == {"tdmpc2": [200, 300], "sac": [200, 300]}
    rows = summarize(tmp_path).rows
    assert sorted((r.method, r.step) for r in rows) == [
        ("sac", 200), ("sac", 300), ("tdmpc2", 200), ("tdmpc2", 300)]  # fmt: skip


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_the_harness_stops_its_trainers_and_says_how_to_resume(
    tmp_path, signum: int
) -> None:
    """SIGTERM or SIGINT to the harness alone: both trainers stop (none is left running),
    the harness exits with one line saying how to resume, and a rerun resumes."""
    argv = [sys.executable, "-m", "stagegym.cli", "harness", "run", "--methods", "tdmpc2",
            "--tasks", "ToyPickPlace", "--seeds", "1,2", "--steps", "100000",
            "--eval-every", "100000", "--eval-episodes", "1", "--jobs", "2",
            "--sweep-dir", str(tmp_path), "--extra", f"tdmpc2={TINY}", "--no-progress"]  # fmt: skip
    harness = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True, start_new_session=True)
    locks = [tmp_path / "runs" / f"ToyPickPlace-tdmpc2-s{seed}" / "run.lock" for seed in (1, 2)]
    deadline = time.monotonic() + 120
    while not all(lock.exists() and lock.read_text() for lock in locks):
        assert time.monotonic() < deadline and harness.poll() is None, "trainers never started"
        time.sleep(0.2)
    pids = [json.loads(lock.read_text())["pid"] for lock in locks]
    harness.send_signal(signum)  # to the harness alone, not its process group
    _, err = harness.communicate(timeout=120)
    assert harness.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("stagegym harness: stopped by SIG")
    assert "run the same command again to resume" in err
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
