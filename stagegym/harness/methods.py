"""The method registry: method name -> the command line that trains one run of it.

Every learner is run as a subprocess with one flag contract (``--task --seed --steps
--run-dir --run-name --eval-every --eval-episodes --no-progress [--resume]``) and writes
``<run-dir>/<run-name>/results.json`` (:mod:`stagegym.evaluation`), so the harness never
imports a learner: DEMO3 (``demo3_agent``, which stagegym must not import) and the SB3
baselines (``stagegym.baselines``, behind the ``baselines`` extra) are alike to it.

Example:
    >>> cmd = get_method("sac+reward").command(
    ...     task="StageGym/ToyPickPlace-v0", seed=1, steps=1000, run_dir="sweep/runs",
    ...     run_name="ToyPickPlace-sac_reward-s1", eval_every=500, eval_episodes=5)
    >>> cmd[1:7]
    ['-m', 'stagegym.baselines.train', '--algo', 'sac', '--learned-reward', 'true']
    >>> run_name("ToyPickPlace", "sac+reward", 3)
    'ToyPickPlace-sac_reward-s3'
    >>> get_method("sac+demos").fixed_args[-2:]
    ('--demos-in-buffer', 'true')
"""

from __future__ import annotations

import difflib
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from stagegym.errors import UnknownMethodError

__all__ = [
    "METHODS",
    "Method",
    "get_method",
    "register_method",
    "run_name",
]


@dataclass(frozen=True)
class Method:
    """One learner configuration the harness can launch.

    Example:
        >>> get_method("tdmpc2").family, get_method("tdmpc2").module
        ('demo3', 'demo3_agent.train')
    """

    name: str
    """The name sweeps use (``demo3``, ``sac+reward``, ``sac+demos``, ...)."""
    family: str
    """Which code trains it: ``demo3`` (``demo3_agent``) or ``sb3`` (``stagegym.baselines``)."""
    module: str
    """The module run as ``python -m <module>``."""
    fixed_args: tuple[str, ...]
    """Flags that make this method out of its module (``--mode tdmpc2``, ``--algo sac``)."""
    description: str
    """One line for ``stagegym harness methods``."""

    def command(
        self,
        *,
        task: str,
        seed: int,
        steps: int,
        run_dir: str | Path,
        run_name: str,
        eval_every: int,
        eval_episodes: int,
        resume: bool = False,
        extra: Sequence[str] = (),
    ) -> list[str]:
        """The argv that trains one run; ``extra`` comes last, so it may override a flag."""
        command = [sys.executable, "-m", self.module, *self.fixed_args,
                   "--task", task, "--seed", str(seed), "--steps", str(steps),
                   "--run-dir", str(run_dir), "--run-name", run_name,
                   "--eval-every", str(eval_every), "--eval-episodes", str(eval_episodes),
                   "--no-progress"]  # fmt: skip
        if resume:
            command.append("--resume")
        return [*command, *extra]


def _demo3(mode: str, description: str) -> Method:
    return Method(mode, "demo3", "demo3_agent.train", ("--mode", mode), description)


def _sb3(algo: str, learned_reward: bool, description: str, *, demos: bool = False) -> Method:
    # the name is BaselineConfig.method of the run, as its results.json says
    name = algo + ("+demos" if demos else "") + ("+reward" if learned_reward else "")
    fixed = ("--algo", algo, "--learned-reward", "true" if learned_reward else "false")
    if demos:
        fixed += ("--demos-in-buffer", "true")
    return Method(name, "sb3", "stagegym.baselines.train", fixed, description)


#: name -> method, in the order ``stagegym harness methods`` lists them
METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        _demo3("demo3", "DEMO3: BC pretraining, demo oversampling, learned stage reward"),
        _demo3("tdmpc2", "TD-MPC2: the DEMO3 backbone with all three switches off"),
        _demo3("modem", "MoDem-like: pretraining + oversampling, no learned reward"),
        _sb3("sac", False, "SB3 SAC on the sparse stage reward"),
        _sb3("ppo", False, "SB3 PPO on the sparse stage reward"),
        _sb3("sac", True, "SB3 SAC on the learned dense stage reward"),
        _sb3("ppo", True, "SB3 PPO on the learned dense stage reward"),
        _sb3(
            "sac",
            False,
            "SB3 SAC with the demos in its replay buffer at a fixed share of each batch "
            "(RLPD-style)",
            demos=True,
        ),
    )
}


def register_method(method: Method, *, overwrite: bool = False) -> Method:
    """Add a learner that follows the flag contract above (e.g. your own baseline)."""
    if method.name in METHODS and not overwrite:
        raise ValueError(f"method {method.name!r} is already registered (pass overwrite=True)")
    METHODS[method.name] = method
    return method


def get_method(name: str) -> Method:
    """The registered method ``name``; an unknown name lists the known ones."""
    if name in METHODS:
        return METHODS[name]
    close = difflib.get_close_matches(name, list(METHODS), n=2)
    hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise UnknownMethodError(f"unknown method {name!r}.{hint} Known: {', '.join(METHODS)}")


def run_name(task_name: str, method: str, seed: int) -> str:
    """``<TaskName>-<method with + and @ as _>-s<seed>``: the run's folder under
    ``<sweep>/runs``."""
    return f"{task_name}-{method.replace('+', '_').replace('@', '_')}-s{seed}"
