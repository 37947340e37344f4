"""Plots of the learned dense stage reward along episodes, written atomically as PNG.

:func:`plot_stage_rewards` draws any dense-reward curves over the stage bands
``[k - beta, k + beta]``; :func:`plot_learned_reward` draws the output of
:func:`stagegym.reward.cli.learned_reward_rollouts` with it (``stagegym reward plot``).

Example:
    >>> import tempfile, pathlib, numpy as np
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "reward.png"
    >>> curves = [{"dense": np.array([0.1, 0.3, 1.2, 2.0]), "stage": np.array([0, 0, 1, 2]),
    ...            "label": "success", "color": "tab:green"}]
    >>> plot_stage_rewards(curves, out, num_stages=2, beta=1 / 3) == out
    True
    >>> out.read_bytes()[:4]
    b'\\x89PNG'
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stagegym.atomic import atomic_path
from stagegym.extras import require

__all__ = ["plot_learned_reward", "plot_stage_rewards"]

DENSE_REWARD_LABEL = "dense reward  r + beta tanh(delta_r(z))"
_BAND_COLOR = "0.93"


def plot_stage_rewards(
    curves: Sequence[Mapping[str, Any]],
    out: str | os.PathLike,
    *,
    num_stages: int | None = None,
    beta: float | None = None,
    stage_names: Sequence[str] | None = None,
    title: str | None = None,
    xlabel: str = "agent step",
    ylabel: str = DENSE_REWARD_LABEL,
    figsize: tuple[float, float] = (7.5, 4.2),
    dpi: int = 120,
    legend_size: float = 8,
) -> Path:
    """Draw dense-reward curves, one per episode, to the PNG ``out``; returns its path.

    Each curve is a mapping with ``dense``, the reward of steps ``1..T``, and optionally
    ``stage`` (its sparse stage rewards, drawn dashed and faint), ``label`` (its legend
    entry; a label repeated by later curves is listed once) and ``color`` (default: the
    colour cycle). With ``num_stages`` the stage levels ``0..N`` are marked and the y axis is
    fitted to them; with ``beta`` too, the bands ``[k - beta, k + beta]`` of ``k < N`` are
    shaded; ``stage_names`` (``N`` names) label the levels. The legend names the curves, the
    bands and the dashed stage line; ``title`` defaults to "learned dense stage reward".
    """
    matplotlib = require("matplotlib", "reward", "stagegym.reward.plot")
    matplotlib.use("Agg")  # headless: no display on the machines that run this
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=figsize, dpi=dpi)
    # legend entries for what is drawn once, not per curve: the bands and the dashed stage line
    keys: list[Any] = []
    if num_stages is not None:
        for k in range(num_stages):
            if beta is not None:
                ax.axhspan(k - beta, k + beta, color=_BAND_COLOR, zorder=0)
            ax.axhline(k, color="0.75", lw=0.8, ls=":", zorder=1)
        ax.axhline(num_stages, color="0.75", lw=0.8, ls=":", zorder=1)
        if beta is not None and num_stages > 0:
            keys.append(Patch(color=_BAND_COLOR, label=f"stage k +- beta={beta:.2f}: where "
                              "the learned term keeps stage k's reward"))  # fmt: skip
    labelled: set[str] = set()
    for curve in curves:
        label = curve.get("label")
        (line,) = ax.plot(
            np.arange(1, len(curve["dense"]) + 1),
            curve["dense"],
            color=curve.get("color"),
            lw=1.4,
            alpha=0.85,
            label=None if label in labelled else label,
        )
        if curve.get("stage") is not None:
            ax.step(
                np.arange(1, len(curve["stage"]) + 1),
                curve["stage"],
                where="post",
                color=line.get_color(),
                lw=0.8,
                ls="--",
                alpha=0.35,
            )
        if label is not None:
            labelled.add(label)
    if any(curve.get("stage") is not None for curve in curves):
        keys.append(Line2D([], [], color="0.4", lw=0.8, ls="--", alpha=0.6,
                           label="sparse stage reward r (dashed, per curve)"))  # fmt: skip
    if num_stages is not None:
        ax.set_yticks(range(num_stages + 1))
        if stage_names is not None:
            names = [f"{k + 1} {name}" for k, name in enumerate(stage_names)]
            ax.set_yticklabels(["0 (start)", *names])
        ax.set_ylim(-0.5, num_stages + 0.25)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title or "learned dense stage reward", fontsize=9)
    handles = ax.get_legend_handles_labels()[0] + keys
    if handles:
        ax.legend(handles=handles, loc="upper left", fontsize=legend_size)
    fig.tight_layout()
    out = Path(out)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return out


def plot_learned_reward(runs: Mapping[str, Any], out: str | os.PathLike) -> Path:
    """Draw :func:`~stagegym.reward.cli.learned_reward_rollouts`' output to ``out`` (PNG):
    successes green, failures red, over the task's stage bands; returns the path."""
    from stagegym.specs import get_spec

    spec = get_spec(runs["task"])
    curves = [
        {
            "dense": run["dense"],
            "stage": run["stage"],
            "label": "success" if run["success"] else "failure",
            "color": "tab:green" if run["success"] else "tab:red",
        }
        for run in runs["rollouts"]
    ]
    title = f"{spec.name}: learned stage reward ({runs['obs_mode']} obs, beta={runs['beta']:.2f})"
    return plot_stage_rewards(
        curves,
        out,
        num_stages=runs["num_stages"],
        beta=runs["beta"],
        stage_names=spec.stage_names,
        title=title,
    )
