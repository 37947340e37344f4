"""DEMO3 (ICML 2025) on a TD-MPC2 backbone: the reference agent for StageGym.

- :mod:`demo3_agent.config`: :class:`~demo3_agent.config.Demo3Config`, every setting of a run
  (and the ``tdmpc2`` and ``modem`` ablations).
- :mod:`demo3_agent.agent`, :mod:`demo3_agent.world_model`, :mod:`demo3_agent.layers`,
  :mod:`demo3_agent.math`: the agent (MPPI planning, the TD-MPC2 update with DEMO3's stage
  discriminators, phase-1 behavioural cloning) and its parts.
- :mod:`demo3_agent.buffer`: episode replay for the demos and the agent's own episodes.
- :mod:`demo3_agent.trainer`: the training loop of one run; :mod:`demo3_agent.train`: its
  command line, ``python -m demo3_agent.train``.

It needs the ``agent`` extra (torch, tensorboard: ``pip install 'stagegym[agent]'``);
without torch, importing the package raises an
:class:`~stagegym.errors.ExtraNotInstalledError` that says so.
"""

from stagegym.extras import require

__all__: list[str] = []

require("torch", "agent", "demo3_agent (the DEMO3 agent)")
