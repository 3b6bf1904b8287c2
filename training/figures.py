"""Figures of evaluations: the summary bars with 95% intervals (the paper's Figures 15-16)."""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hpsp.platform.fileio import atomic_write_bytes

# The panels of a summary figure, in order: (figure name, axis label). A panel is drawn when
# some summary has the figure (compare has no deaths; run has no success).
SUMMARY_PANELS = (
    ("kills", "kills"),
    ("deaths", "deaths"),
    ("task_time_s", "task time (s)"),
    ("survival_s", "survival (s)"),
    ("survival_rate", "survival rate"),
)
PANEL_SIZE_IN = (3.0, 3.2)
DPI = 120


def save_figure(fig, path: Path, kinds: Sequence[str], dpi: int) -> list[Path]:
    """Writes ``fig`` as each of ``kinds`` ("png", "svg") beside ``path`` (same stem): all drawn
    first, then each written atomically. No date or software stamp, so that the same figure
    gives the same bytes."""
    from matplotlib import rc_context

    images = {}
    with rc_context({"svg.hashsalt": "hpsp"}):
        for kind in kinds:
            buffer = io.BytesIO()
            metadata = {"Software": None} if kind == "png" else {"Date": None}
            fig.savefig(buffer, format=kind, dpi=dpi, metadata=metadata)
            images[kind] = buffer.getvalue()
    return [atomic_write_bytes(path.with_suffix(f".{k}"), data) for k, data in images.items()]


def summary_figure(summaries: Mapping[str, Mapping[str, Any]], out: Path, title: str = "") -> Path:
    """Writes a PNG of bars, one per summary in each panel, with 95% intervals as error bars.

    Args:
        summaries: label -> a summary holding ``figures``: figure name -> ``{"mean", "ci_low",
            "ci_high"}`` (a team of ``evaluation.summarise``'s ``teams``, a side of a
            comparison). Labels name the bars: a team and its policies, a policy.
        out: the .png to write (atomically).
        title: the figure's title.

    Raises:
        ValueError: no summaries, or none with a figure of ``SUMMARY_PANELS``.
    """
    from matplotlib import colormaps
    from matplotlib.figure import Figure  # no pyplot: no display, no global figure state
    from matplotlib.patches import Patch

    if not summaries:
        raise ValueError("summaries must hold at least one summary, got none")
    panels = [
        (name, label)
        for name, label in SUMMARY_PANELS
        if any(name in s.get("figures", {}) for s in summaries.values())
    ]
    if not panels:
        raise ValueError(
            f"summaries have none of the figures {[name for name, _ in SUMMARY_PANELS]}"
        )
    labels = list(summaries)
    colours = [colormaps["tab10"](k % 10) for k in range(len(labels))]
    width, height = PANEL_SIZE_IN
    fig = Figure(figsize=(width * len(panels), height + 0.3 * len(labels)), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (name, axis_label) in zip(axes, panels, strict=True):
        for k, label in enumerate(labels):
            f = summaries[label].get("figures", {}).get(name)
            if f is None or not math.isfinite(f["mean"]):
                continue
            low = max(0.0, f["mean"] - f["ci_low"])
            high = max(0.0, f["ci_high"] - f["mean"])
            ax.bar(k, f["mean"], color=colours[k])
            ax.errorbar(k, f["mean"], yerr=[[low], [high]], color="black", capsize=5, lw=1.2)
        ax.set_title(axis_label, fontsize="medium")
        ax.set_xticks([])
        ax.set_ylim(bottom=0.0)
        ax.grid(axis="y", alpha=0.3)
    fig.legend(
        handles=[Patch(color=colours[k], label=label) for k, label in enumerate(labels)],
        loc="outside lower center",
        ncols=min(len(labels), 3),
        fontsize="small",
    )
    fig.suptitle((title + "\n" if title else "") + "means with 95% confidence intervals")
    return save_figure(fig, Path(out), ("png",), DPI)[0]


def run_summaries(summary: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """``evaluation.summarise``'s teams as ``summary_figure`` takes them: label "team
    (policies)" -> the team's summary."""
    return {
        f"{team} ({', '.join(t['policies'])})": t for team, t in summary.get("teams", {}).items()
    }
