"""The shipped demonstrations of every task, as a user meets them.

For each of the 16 paper tasks: ``load(id)`` finds the file through the manifest (hash
checked), holds at least the paper's count of episodes, all successful, the file validates
against the task's env, and the first episodes' actions replayed from their seeds reproduce
their stage rewards: open loop, or, where a contact-rich scene drifts on a CPU other than the
recording one's (HumanoidTransportBox's second episode on an AMD EPYC machine), with
the recorded simulator states restored where it drifts (``ship`` itself demands open loop
where it writes the file). Replaying every episode of every file takes about ten
CPU-minutes (PegInsertion's 100 alone ~4), so CI replays two per task; ``stagegym demos
verify`` replays them all (and ``stagegym demos ship`` refuses to write a file that does not
replay).
"""

from __future__ import annotations

import pytest

from stagegym.demos.generate import ship_count, verify_shipped
from stagegym.demos.manifest import read_manifest
from stagegym.specs import TASKS

_MARKS = {"maniskill": pytest.mark.maniskill, "metaworld": pytest.mark.metaworld,
          "robosuite": pytest.mark.robosuite}  # fmt: skip
PAPER_TASKS = [spec for spec in TASKS.values() if spec.in_paper]


def test_every_paper_task_ships_demos_at_the_papers_count():
    datasets = read_manifest()["datasets"]
    assert len(PAPER_TASKS) == 16
    missing = [spec.name for spec in PAPER_TASKS if spec.id not in datasets]
    assert not missing, f"no shipped demos for {missing}"
    short = {
        spec.name: datasets[spec.id]["count"]
        for spec in PAPER_TASKS
        if datasets[spec.id]["count"] < spec.paper_demos
    }
    assert not short, f"fewer episodes than the paper's count: {short}"


@pytest.mark.parametrize(
    "spec", [pytest.param(s, id=s.name, marks=_MARKS[s.backend]) for s in PAPER_TASKS]
)
def test_shipped_demos_load_validate_and_replay(spec):
    result = verify_shipped(spec.id, episodes=2)
    assert result.episodes >= ship_count(spec.id) == spec.paper_demos
    assert result.successful == result.episodes, "every shipped episode must be successful"
    assert result.replayed == 2 and result.reproduced == 2, (
        f"{spec.name}: only {result.reproduced} of {result.replayed} replayed episodes "
        "reproduce their stage rewards"
    )


@pytest.mark.robotics
def test_fetch_pick_and_place_ships_ten_demos_that_load_validate_and_replay():
    """Beyond the paper: 10 compact episodes (ship_count's default); two replayed, as for
    the paper's tasks (``stagegym demos verify`` replays all ten)."""
    from stagegym.demos import load

    task = "StageGym/FetchPickAndPlace-v0"
    result = verify_shipped(task, episodes=2)
    assert result.ok and result.episodes == ship_count(task) == 10
    assert result.reproduced == result.replayed == 2
    entry = read_manifest()["datasets"][task]
    assert entry["count"] == 10 and entry["replay_reproduces"] == "10/10"
    with load(task, obs_mode="state", cameras=()) as ds:  # compact: rendered from states
        episode = ds[0]
        assert episode.observations["goal"].shape == (episode.num_samples + 1, 3)
