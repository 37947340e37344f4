"""What a DEMO3 run's stage discriminators say about progress: the learned term
``tanh(delta_k(z))`` on the run's own latest episodes (and its demos), by stage, by whether
the episode later passed that stage, and by how many steps before it passed.

A term that shapes rises as the transition nears and sits low in episodes that never pass;
one that has memorised its episodes is near +1 at every step of a passing episode and near
-1 at every step of a failing one, whatever the distance to the transition (with state
observations the objects' positions, which do not change before the first grasp, are
enough to recognise an episode).

Usage::

    python -m demo3_agent.probe RUN_DIR [--episodes 40]

It prints one table per stage: rows ``passes in 1-2 / 3-5 / 6-10 / 11-20 / >20 steps`` and
``never passes``, columns the online episodes' and the demos' mean term and counts.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import torch

from demo3_agent.agent import Demo3Agent
from demo3_agent.buffer import EpisodeBuffer
from demo3_agent.evaluate import load_run, read_run_config
from demo3_agent.trainer import agent_obs_shapes, load_demos
from stagegym import training
from stagegym.core import is_image_key
from stagegym.reward import steps_to_next_stage

__all__ = ["BUCKETS", "learned_terms", "main", "probe"]

#: (label, lowest, highest) steps before the episode passes the stage
BUCKETS = [("1-2", 1, 2), ("3-5", 3, 5), ("6-10", 6, 10), ("11-20", 11, 20), (">20", 21, 10**9)]


def learned_terms(
    agent: Demo3Agent, episode: dict[str, Any]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step ``t`` of ``episode``: its stage ``r_t``, steps until it passes that stage
    (``T`` if never) and ``tanh(delta_{r_t}(z_{t+1}))`` (0 at the last stage)."""
    reward = np.asarray(episode["reward"]).astype(np.int64)
    reached = {key: np.asarray(states)[1:] for key, states in episode["obs"].items()}
    return reward, steps_to_next_stage(reward), agent.learned_term(reached, reward)


def probe(run_dir: str | Path, episodes: int = 40) -> str:
    """The tables for the DEMO3 run folder ``run_dir`` (its checkpoint's discriminators, its
    last ``episodes`` online episodes and its demos), as text."""
    run_dir = Path(run_dir)
    env = training.make_env(read_run_config(run_dir))
    try:  # one env for the agent's shapes and the demos' image size, as the trainer has
        cfg, agent, state, _ = load_run(run_dir, env=env)
        shapes = agent_obs_shapes(env, cfg)
    finally:
        env.close()
    torch.set_num_threads(1)
    online = EpisodeBuffer.load_episodes(run_dir / "episodes")[-episodes:]
    image_size = next((shape[0] for key, shape in shapes.items() if is_image_key(key)), None)
    demos = load_demos(cfg, list(shapes), image_size)
    lines = [f"{run_dir} at step {state['step']}: the last {len(online)} online episodes, "
             f"{len(demos)} demos; mean tanh(delta_k) (count)"]  # fmt: skip
    table = {}
    for source, group in (("online", online), ("demos", demos)):
        for episode in group:
            reward, until, term = learned_terms(agent, episode)
            for k, steps, value in zip(reward, until, term, strict=True):
                if k >= agent.num_stages:
                    continue
                row = "never passes" if steps >= len(reward) else next(
                    label for label, low, high in BUCKETS if low <= steps <= high)  # fmt: skip
                table.setdefault((int(k), row, source), []).append(float(value))
    for k in range(agent.num_stages):
        lines += ["", f"stage {k}:", f"{'':>18} {'online':>16} {'demos':>16}"]
        for row in [label for label, _, _ in BUCKETS] + ["never passes"]:
            cells = []
            for source in ("online", "demos"):
                values = table.get((k, row, source), [])
                cells.append(f"{np.mean(values):+.2f} ({len(values):4d})" if values else "-")
            name = row if row == "never passes" else f"passes in {row}"
            lines.append(f"{name:>18} {cells[0]:>16} {cells[1]:>16}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """The command line (``argv``: the arguments, default ``sys.argv[1:]``)."""
    parser = argparse.ArgumentParser(
        prog="python -m demo3_agent.probe", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("run_dir", type=Path, help="a demo3_agent.train run folder")
    parser.add_argument("--episodes", type=int, default=40, help="latest online episodes")
    args = parser.parse_args(argv)
    print(probe(args.run_dir, args.episodes))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
