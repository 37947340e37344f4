"""benchmarks/bench_agent.py: every mode timed, and the public kit's subprocess driven with our
settings (a fake kit here: the real one needs its own venv)."""

from __future__ import annotations

import importlib.util
import itertools
import json
import re
import sys
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_agent.py"
_spec = importlib.util.spec_from_file_location("bench_agent", _PATH)
assert _spec is not None and _spec.loader is not None
bench = importlib.util.module_from_spec(_spec)
sys.modules["bench_agent"] = bench
_spec.loader.exec_module(bench)

#: a config small enough for a test (eager: no compilation), with the kit flags of a
#: reproducible one
TINY = bench.BenchConfig(
    {"model_size": "1M", "latent_dim": 32, "mlp_dim": 32, "enc_dim": 32, "num_q": 2,
     "num_samples": 16, "iterations": 1, "num_elites": 4, "num_pi_trajs": 2,
     "batch_size": 8, "obs": "state", "compile": False},
    {"state": (5,)}, 2, ("--size", "1M"),
)  # fmt: skip

FAKE_KIT = """\
import json, os, sys
open(os.environ["FAKE_KIT_ARGV"], "w").write(json.dumps(sys.argv[1:]))
print(json.dumps({"update_ms": {"median": 10.0}, "act_ms": {"median": 30.0}, "params": 123,
                  "num_elites": int(os.environ.get("FAKE_ELITES", 4)), "num_pi_trajs": 2}))
"""


@pytest.fixture
def tiny(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(bench.CONFIGS, "tiny", TINY)


def _kit(tmp_path: Path, set_up: bool = True) -> tuple[Path, Path]:
    kit, home = tmp_path / "kit", tmp_path / "home"
    kit.mkdir()
    (kit / "time_official.py").write_text(FAKE_KIT)
    (kit / "setup.sh").write_text("exit 0\n")
    if set_up:
        (home / ".venv" / "bin").mkdir(parents=True)
        (home / ".venv" / "bin" / "python").symlink_to(sys.executable)
        (home / "build" / "tdmpc2").mkdir(parents=True)
        (home / "build" / "tdmpc2" / "tdmpc2.py").write_text("")
    return kit, home


def test_every_mode_timed(tiny: None, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--configs", "tiny", "--threads", "1", "--repeats", "2", "--replay-episodes", "3"]
    assert bench.main(argv) == 0
    out = capsys.readouterr().out
    rows = {line.split()[1]: line for line in out.splitlines() if line.startswith("tiny ")}
    assert set(rows) == {"tdmpc2", "modem", "demo3"}
    assert rows["tdmpc2"].split()[6] == "-"  # no overhead over itself
    assert rows["demo3"].split()[7] == "%"
    assert "DEMO3 over tdmpc2" in out
    assert "DEMO3 over modem" in out  # the learned reward's own share


def test_several_thread_counts_time_every_config_at_each(
    tiny: None, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--configs", "tiny", "--modes", "tdmpc2,demo3", "--threads", "1,2", "--repeats", "1",
            "--replay-episodes", "3"]  # fmt: skip
    assert bench.main(argv) == 0
    out = capsys.readouterr().out
    assert "1,2 torch thread(s)" in out
    rows = [line.split()[:2] for line in out.splitlines() if re.match(r"tiny/\dt ", line)]
    assert rows == [["tiny/1t", "tdmpc2"], ["tiny/1t", "demo3"], ["tiny/2t", "tdmpc2"],
                    ["tiny/2t", "demo3"]]  # fmt: skip
    assert "tiny/2t: DEMO3 over tdmpc2" in out
    with pytest.raises(SystemExit):
        bench.main(["--configs", "tiny", "--threads", "1,two"])


def test_a_mode_with_config_fields_is_a_row_of_its_own(
    tiny: None, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--configs", "tiny", "--modes", "tdmpc2,demo3,demo3:disc_per_class=2", "--threads",
            "1", "--repeats", "1", "--replay-episodes", "3"]  # fmt: skip
    assert bench.main(argv) == 0
    out = capsys.readouterr().out
    rows = {line.split()[1] for line in out.splitlines() if line.startswith("tiny ")}
    assert rows == {"tdmpc2", "demo3", "demo3:disc_per_class=2"}
    assert "tiny: DEMO3:disc_per_class=2 over tdmpc2" in out
    with pytest.raises(SystemExit):
        bench.main([*argv[:2], "--modes", "demo3:disc_per_klass=2"])
    assert "unknown Demo3Config field(s) ['disc_per_klass']" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.main([*argv[:2], "--modes", "demo3:disc_per_class"])
    assert "expected FIELD=VALUE" in capsys.readouterr().err


def test_reference_runs_the_kit_with_our_settings(
    tiny: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    kit, home = _kit(tmp_path)
    monkeypatch.setenv("FAKE_KIT_ARGV", str(tmp_path / "argv.json"))
    argv = ["--configs", "tiny", "--modes", "tdmpc2,demo3", "--threads", "1", "--repeats", "1",
            "--replay-episodes", "3", "--reference", str(kit), "--kit-home", str(home)]  # fmt: skip
    assert bench.main(argv) == 0
    passed = json.loads((tmp_path / "argv.json").read_text())
    flags = {a: b for a, b in itertools.pairwise(passed) if a[:2] == "--" and b[:2] != "--"}
    assert passed[:2] == ["--size", "1M"]
    assert flags["--threads"] == "1" and flags["--batch-size"] == "8"
    assert flags["--num-samples"] == "16" and flags["--iterations"] == "1"
    assert flags["--obs-dim"] == "5" and flags["--action-dim"] == "2"
    assert flags["--repeats"] == "1" and "--json" in passed
    out = capsys.readouterr().out
    public = next(line for line in out.splitlines() if line.split()[:2] == ["tiny", "public"])
    assert public.split()[3:7] == ["10.0", "-", "30.0", "40.0"]
    assert "ours (tdmpc2 mode) / public TD-MPC2" in out
    assert "ours (demo3 mode) / public TD-MPC2" in out and "(target <= 0.5: " in out


def test_reference_mismatch_is_a_failure(
    tiny: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    kit, home = _kit(tmp_path)
    monkeypatch.setenv("FAKE_KIT_ARGV", str(tmp_path / "argv.json"))
    monkeypatch.setenv("FAKE_ELITES", "64")
    argv = ["--configs", "tiny", "--modes", "tdmpc2", "--threads", "1", "--repeats", "1",
            "--replay-episodes", "3", "--reference", str(kit), "--kit-home", str(home)]  # fmt: skip
    assert bench.main(argv) == 1
    assert "the kit ran num_elites=64, ours is 4" in capsys.readouterr().err


def test_reference_not_set_up_names_the_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    kit, home = _kit(tmp_path, set_up=False)
    argv = ["--configs", "state-toy", "--reference", str(kit), "--kit-home", str(home)]
    assert bench.main(argv) == 2
    err = capsys.readouterr().err
    assert "is not set up" in err and f"KIT_HOME={home} PYTHON=" in err
    assert f"bash {kit / 'setup.sh'}" in err


def test_cpu_clock_refused_with_reference(tmp_path: Path) -> None:
    kit, _ = _kit(tmp_path)
    with pytest.raises(SystemExit):
        bench.main(["--cpu", "--reference", str(kit)])
