"""Phase-1 BC from pixels with a chosen camera set, then the BC policy on the demos' own
initial layouts (reset seeds 0-9) and on the evaluation seeds: ``python bc_camera_sets.py
CAMERAS BC_STEPS [DEMOS]`` (e.g. ``hand 2000``; the `cpu` preset, seed 1, the shipped 10
demos or all of the file DEMOS; a scratch run folder under /tmp)."""

import shutil
import sys
import tempfile
from pathlib import Path

from bc_on_demo_layouts import report

from demo3_agent import trainer
from demo3_agent.config import Demo3Config
from stagegym import training


def main(cameras: list[str], bc_steps: int, demos: str | None = None) -> None:
    make_env = training.make_env

    def with_cameras(cfg, **kwargs):  # the trainer's envs, with only these cameras
        kwargs.setdefault("cameras", cameras)
        return make_env(cfg, **kwargs)

    training.make_env = with_cameras
    run = Path(tempfile.mkdtemp()) / f"bc-{'-'.join(cameras)}"
    cfg = Demo3Config(task="StageGym/ToyPickPlace-v0", mode="modem", preset="cpu", obs="rgb",
                      seed=1, steps=100, bc_steps=bc_steps, bc_eval_every=1000, threads=1,
                      device="cpu", save_video=False, run_dir=str(run.parent),
                      run_name=run.name, eval_episodes=10, demos=demos,
                      num_demos=None if demos is None else 10**6)  # fmt: skip
    run_trainer = trainer.Trainer(cfg, run, progress=False)
    print("observation keys", run_trainer.keys)
    run_trainer.pretrain_bc()
    report(cfg, run_trainer.agent, run_trainer.eval_envs, label=",".join(cameras))
    shutil.rmtree(run.parent, ignore_errors=True)


if __name__ == "__main__":
    main(sys.argv[1].split(","), int(sys.argv[2]), *sys.argv[3:4])
