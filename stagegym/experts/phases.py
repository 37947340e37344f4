"""A scripted expert as an ordered list of phases, stepped once per agent step.

Each :class:`Phase` has a name and a ``step(scene) -> (command, done)`` function: ``scene``
is whatever the expert measured this agent step, ``command`` whatever it turns into an action
(a hand goal, joint targets, ...). :class:`PhaseMachine` runs the current phase; once it is
done the next phase in the list starts. A phase with ``chain=True`` hands over at once: its
successor runs in the same agent step and its command is the one used. ``PhaseMachine.t``
counts the agent steps since the current phase started (0 in the step it started).

Example:
    >>> def hold_for(n):  # command (goal, phase name); done in the phase's n-th agent step
    ...     return lambda goal: ((goal, machine.name), machine.t >= n)
    >>> machine = PhaseMachine(
    ...     [
    ...         Phase("wait", hold_for(2), chain=True),  # the step it ends in runs "go"
    ...         Phase("go", hold_for(1)),
    ...         Phase("end", hold_for(9)),
    ...     ]
    ... )
    >>> [machine.step(0.5) for _ in range(4)]
    [(0.5, 'wait'), (0.5, 'go'), (0.5, 'go'), (0.5, 'end')]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Phase", "PhaseMachine"]


@dataclass(frozen=True)
class Phase:
    """One phase of a scripted expert."""

    name: str
    step: Callable[[Any], tuple[Any, bool]]
    """``step(scene) -> (command, done)``: this agent step's command, and whether to move on."""
    chain: bool = False
    """When done, run the next phase in the same agent step (its command replaces ours)."""


class PhaseMachine:
    """Steps through ``phases`` in order (see the module docstring); the last never ends."""

    def __init__(self, phases: Sequence[Phase]) -> None:
        self.phases = tuple(phases)
        self._index = {phase.name: i for i, phase in enumerate(self.phases)}
        self.reset()

    def reset(self) -> None:
        """Back to the first phase."""
        self.start(self.phases[0].name)

    def start(self, name: str) -> None:
        """Make ``name`` the current phase, started in this agent step (``t = 0``)."""
        self._current = self._index[name]
        self.t = 0

    @property
    def name(self) -> str:
        """The current phase's name."""
        return self.phases[self._current].name

    def step(self, scene: Any) -> Any:
        """One agent step: advance ``t``, run the current phase (and the ones it chains to)
        and return the command of the last one run."""
        self.t += 1
        while True:
            phase = self.phases[self._current]
            command, done = phase.step(scene)
            if not done or self._current + 1 == len(self.phases):
                return command
            self.start(self.phases[self._current + 1].name)
            if not phase.chain:
                return command
