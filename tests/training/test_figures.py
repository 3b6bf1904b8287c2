"""The summary figure: bars per policy with their 95% intervals, written as a PNG."""

from __future__ import annotations

import cv2
import pytest

from hpsp.training.figures import summary_figure


def figures(kills: float, half: float) -> dict:
    return {
        "figures": {
            "kills": {"mean": kills, "ci_low": kills - half, "ci_high": kills + half},
            "task_time_s": {"mean": 60.0, "ci_low": 50.0, "ci_high": 70.0},
        }
    }


def test_the_summary_figure_is_a_png_with_a_panel_per_figure_present(tmp_path):
    out = summary_figure({"A: fsm": figures(2.0, 0.5), "B: ckpt": figures(3.0, 1.0)},
                         tmp_path / "summary.png", "a comparison")  # fmt: skip
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] > 1.5 * img.shape[0]  # two panels side by side
    assert img.std() > 10  # bars, not a blank page
    assert [p.name for p in tmp_path.iterdir()] == ["summary.png"]


@pytest.mark.parametrize(
    ("summaries", "message"),
    [({}, "summaries must hold at least one summary"), ({"A": {"figures": {}}}, "none of")],
)
def test_nothing_to_draw_is_refused_and_nothing_written(tmp_path, summaries, message):
    with pytest.raises(ValueError, match=message):
        summary_figure(summaries, tmp_path / "summary.png")
    assert not list(tmp_path.iterdir())
