"""One trainer per run folder: a second one is refused with a message naming the folder and
the live process; the lock of a killed trainer is reported and taken over."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

TOY = ["--task", "ToyPickPlace", "--obs", "state", "--no-progress"]
SAC = [sys.executable, "-m", "stagegym.baselines.train", *TOY, "--learning-starts", "100",
       "--eval-episodes", "1", "--device", "cpu", "--threads", "1"]  # fmt: skip


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"no {path} after {timeout} s"
        time.sleep(0.05)


def test_a_second_trainer_on_a_live_run_folder_is_refused(tmp_path: Path, capsys) -> None:
    pytest.importorskip("stable_baselines3")
    from demo3_agent.train import main as demo3_main
    from stagegym.baselines.train import main as sac_main

    where = ["--run-dir", str(tmp_path), "--run-name", "run"]
    live = subprocess.Popen([*SAC, *where, "--steps", "100000", "--eval-every", "100000"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        _wait_for(tmp_path / "run" / "config.json", live)  # written once the run holds it
        second = subprocess.run([*SAC, *where, "--steps", "100", "--eval-every", "100"],
                                capture_output=True, text=True, timeout=300)  # fmt: skip
        assert second.returncode != 0
        assert "Traceback" not in second.stderr
        assert f"error: {tmp_path / 'run'} is in use by pid {live.pid}" in second.stderr
        small = [*where, "--steps", "100", "--eval-every", "100"]
        assert sac_main([*small[:-4], *TOY, "--steps", "100", "--resume"]) != 0
        assert demo3_main([*where, "--task", "ToyPickPlace", "--obs", "state", "--steps",
                           "100", "--no-progress", "--resume"]) != 0  # fmt: skip
        err = capsys.readouterr().err
        assert err.count(f"is in use by pid {live.pid}") == 2
    finally:
        live.kill()
        live.communicate()
    # the killed trainer's lock is stale: reported, taken over, the run goes on
    assert live.returncode == -signal.SIGKILL
    again = [*where, *TOY, "--steps", "100", "--eval-every", "100", "--learning-starts", "50",
             "--eval-episodes", "1", "--resume"]  # fmt: skip
    assert sac_main(again) == 0
    err = capsys.readouterr().err
    assert f"stale lock of pid {live.pid}" in err and "taking it over" in err
    assert not (tmp_path / "run" / "run.lock").exists()  # released at the end
    assert os.environ.get("OMP_NUM_THREADS") == "1"


def test_lock_unit_behaviour(tmp_path: Path) -> None:
    from stagegym.errors import RunLockedError, RunWarning
    from stagegym.runlock import LOCK_FILE, RunLock

    with RunLock(tmp_path) as lock:
        record = (tmp_path / LOCK_FILE).read_text()
        assert f'"pid": {os.getpid()}' in record and lock.host in record
        with pytest.raises(RunLockedError, match=rf"{tmp_path} is in use by pid {os.getpid()}"):
            RunLock(tmp_path).acquire()
    assert not (tmp_path / LOCK_FILE).exists()
    # a lock file left by a process that is gone (its flock went with it)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    pid = int(dead.stdout)
    (tmp_path / LOCK_FILE).write_text(f'{{"pid": {pid}, "host": "{lock.host}"}}')
    with pytest.warns(RunWarning, match=f"stale lock of pid {pid} on host"), RunLock(tmp_path):
        pass
    # a half-written lock file (its writer killed mid-write) is no holder either
    (tmp_path / LOCK_FILE).write_text('{"pid": ')
    with RunLock(tmp_path):
        pass


def test_a_waiting_acquire_blocks_until_the_holder_releases(tmp_path: Path) -> None:
    from stagegym.runlock import RunLock

    held = RunLock(tmp_path).acquire()
    seen, order = [], []

    def waiter() -> None:
        lock = RunLock(tmp_path).acquire(wait=True, on_wait=seen.append)
        order.append("waiter")
        lock.release()

    thread = threading.Thread(target=waiter)
    thread.start()
    time.sleep(0.5)
    assert thread.is_alive() and [h["pid"] for h in seen] == [os.getpid()]
    order.append("holder")
    held.release()
    thread.join(10)
    assert not thread.is_alive() and order == ["holder", "waiter"]
