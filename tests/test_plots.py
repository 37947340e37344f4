"""What the plots say: titles, the legend of the stage bands, x limits of one-point curves,
and the TensorBoard tags of DEMO3's phase 1 (against BC updates, and named so)."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
import pytest

from stagegym.evaluation import interaction_limits, plot_success
from stagegym.reward.plot import plot_stage_rewards

matplotlib.use("Agg")


@pytest.fixture
def saved(monkeypatch: pytest.MonkeyPatch) -> list:
    """The figures saved while a test runs, looked at before they are closed."""
    from matplotlib.figure import Figure

    figures = []
    real = Figure.savefig

    def spy(self, *args, **kwargs):
        figures.append(
            {
                "xlim": [tuple(ax.get_xlim()) for ax in self.axes],
                "titles": [ax.get_title() for ax in self.axes],
                "legends": [
                    [t.get_text() for t in ax.get_legend().get_texts()] if ax.get_legend() else []
                    for ax in self.axes
                ],
            }
        )
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", spy)
    return figures


def test_a_one_point_success_curve_starts_at_zero(saved, tmp_path: Path) -> None:
    point = {"step": 2000, "success_rate": 0.5, "max_stage": 1.5}
    plot_success([point], tmp_path / "success.png", "ToyPickPlace", num_stages=2)
    assert (tmp_path / "success.png").read_bytes()[:4] == b"\x89PNG"
    (figure,) = saved
    for low, high in figure["xlim"]:  # was 1900 .. 2100: matplotlib centres a lone point
        assert low <= 0 < 2000 < high <= 2100
    plot_success([], tmp_path / "empty.png", "ToyPickPlace", num_stages=2)
    assert saved[1]["xlim"][0] == pytest.approx(interaction_limits([]))


def test_the_bc_start_point_is_inside_the_limits(saved, tmp_path: Path) -> None:
    start = {"success_rate": 0.2, "max_stage": 1.0}
    points = [{"step": s, "success_rate": 0.5, "max_stage": 1.0} for s in (500, 1000)]
    plot_success(points, tmp_path / "s.png", "t", num_stages=2, start=start)
    low, high = saved[0]["xlim"][0]
    assert low < 0 and high == pytest.approx(1050)


def test_learned_reward_plot_has_a_title_and_a_legend_for_the_bands(saved, tmp_path) -> None:
    curves = [{"dense": np.array([0.1, 0.3, 1.2]), "stage": np.array([0, 1, 2]),
               "label": "success"}]  # fmt: skip
    plot_stage_rewards(curves, tmp_path / "r.png", num_stages=2, beta=1 / 3)
    (figure,) = saved
    assert figure["titles"] == ["learned dense stage reward"]
    legend = figure["legends"][0]
    assert legend[0] == "success"
    assert any(text.startswith("stage k +- beta=0.33") for text in legend)
    assert any("dashed" in text for text in legend)
    plot_stage_rewards(curves, tmp_path / "t.png", num_stages=2, title="mine")
    assert saved[1]["titles"] == ["mine"]
    assert not any("beta" in text for text in saved[1]["legends"][0])  # no band drawn


def test_phase1_tensorboard_tags_name_their_axis(tmp_path: Path) -> None:
    pytest.importorskip("torch.utils.tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from demo3_agent.logger import Logger

    logger = Logger(tmp_path, axes={"bc": "bc_step"})
    logger.log(100, {"bc/loss": 0.5})
    logger.log(1000, {"bc/eval/success_rate": 0.4})
    logger.log(250, {"eval/success_rate": 0.6})
    logger.close()
    events = EventAccumulator(str(tmp_path / "tb"))
    events.Reload()
    tags = sorted(events.Tags()["scalars"])
    assert tags == ["bc_by_bc_step/eval/success_rate", "bc_by_bc_step/loss", "eval/success_rate"]
    assert [e.step for e in events.Scalars("bc_by_bc_step/eval/success_rate")] == [1000]
    # the CSV keeps the key as it was
    assert (tmp_path / "bc.csv").read_text().splitlines()[0] == "step,bc/loss,bc/eval/success_rate"
