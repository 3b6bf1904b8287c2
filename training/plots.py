"""Learning curves of training runs (paper Figures 5-10): episode metrics against frames, or
against the run's wall time (learning per CPU-hour)."""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hpsp.training.figures import save_figure

DEFAULT_METRICS = ("return", "kills")
# Columns of episodes.csv that are not learning curves: the x axis, the worker's index and the
# episode's seed.
NOT_METRICS = ("frames", "worker", "seed", "wall_s")
# What a curve may be drawn against: episodes.csv's column, the axis's label, its scale.
X_AXES = {"frames": ("frames", 1.0), "wall_s": ("wall time, minutes", 1 / 60)}
MAX_SHORT_RUN_WINDOW_EPISODES = 50
PANEL_SIZE_IN = (8.0, 3.0)
DPI = 150
POINTS_PER_OPAQUE_SPOT = 300  # raw points get alpha 300 / episodes, within [0.03, 0.4]
MEAN_GRID_POINTS = 200  # where the runs of a label are averaged, across their common frames


class PlotInputError(ValueError):
    """Bad input to a plot; ``parameter`` names the argument at fault (``runs``, ``smooth``...)."""

    def __init__(self, parameter: str, reason: str):
        super().__init__(f"{parameter}: {reason}")
        self.parameter = parameter
        self.reason = reason


@dataclass(frozen=True)
class RunLog:
    """A run's episodes, sorted by frames: every numeric column of its episodes.csv.

    An empty cell (of a row cut short while the run writes it) is NaN, and so is one that says
    nan; a column with any text in it (outcome) is left out.
    """

    path: Path
    columns: dict[str, np.ndarray]
    x: str = "frames"  # the column the curves are drawn against (X_AXES)

    @property
    def metrics(self) -> tuple[str, ...]:
        return tuple(name for name in self.columns if name not in NOT_METRICS)

    def curve(self, metric: str) -> tuple[np.ndarray, np.ndarray]:
        """The x (frames, or wall time) and values of the episodes that have a value of
        ``metric``."""
        values = self.columns[metric]
        finite = np.isfinite(values)
        return self.columns[self.x][finite], values[finite]

    def smoothed(self, metric: str, window: int) -> tuple[np.ndarray, np.ndarray]:
        """The moving average of ``metric``, each mean at its window's last episode's frames."""
        frames, values = self.curve(metric)
        return frames[window - 1 :], moving_average(values, window)


@dataclass(frozen=True)
class PlotRequest:
    """A checked plot: the runs' logs, what to draw, and where."""

    logs: tuple[RunLog, ...]
    labels: tuple[str, ...]
    metrics: tuple[str, ...]
    windows_episodes: tuple[int, ...]  # of each run's moving average
    out: Path
    mean: bool = False  # runs that share a label drawn as one mean curve (``mean_curve``)
    x: str = "frames"  # what the curves are drawn against (X_AXES)

    @property
    def paths(self) -> list[Path]:
        return [self.out, self.out.with_suffix(".svg")]

    def groups(self) -> list[tuple[str, list[int]]]:
        """(label, the indices of its runs), in the order labels first appear; a run each
        unless ``mean``."""
        if not self.mean:
            return [(label, [i]) for i, label in enumerate(self.labels)]
        return label_groups(self.labels)


def label_groups(labels: Sequence[str]) -> list[tuple[str, list[int]]]:
    """(label, the indices that carry it), in the order labels first appear."""
    return [(label, [i for i, other in enumerate(labels) if other == label])
            for label in dict.fromkeys(labels)]  # fmt: skip


def _numbers(cells: list[str | None]) -> np.ndarray | None:
    """The cells as numbers, an empty or missing cell as NaN; None if one is text."""
    try:
        return np.array([float(c) if c else math.nan for c in cells])
    except ValueError:
        return None


def read_run(run: str | os.PathLike, x: str = "frames") -> RunLog:
    """Reads ``RUN/episodes.csv`` by column name; columns it does not know are kept if numeric.
    Its curves are drawn against ``x`` (a key of ``X_AXES``), by which the episodes are sorted.

    Raises:
        PlotInputError: (``runs``) no such folder, no episodes.csv, no rows or no frames column;
            (``x``) an axis not known, or a column the log lacks (a run older than wall_s).
    """
    if x not in X_AXES:
        raise PlotInputError("x", f"must be one of {', '.join(X_AXES)}, got {x!r}")
    run = Path(run)
    if not run.is_dir():
        raise PlotInputError("runs", f"run '{run}' is not a folder")
    path = run / "episodes.csv"
    if not path.is_file():
        raise PlotInputError("runs", f"run '{run}' has no episodes.csv (is it a training run?)")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        names = [n for n in reader.fieldnames or () if n]
    if not rows:
        raise PlotInputError("runs", f"run '{run}' has no finished episodes in episodes.csv yet")
    columns = {}
    for name in names:
        # A text column (outcome) is left out; a number column may miss a cell in a cut row.
        values = _numbers([row.get(name) for row in rows])
        if values is not None and np.isfinite(values).any():
            columns[name] = values
    if "frames" not in columns:
        raise PlotInputError("runs", f"run '{run}': episodes.csv has no numeric 'frames' column")
    if x not in columns:
        raise PlotInputError("x", f"run '{run}': episodes.csv has no numeric '{x}' column (a "
                             "run begun before hpsp logged it)")  # fmt: skip
    kept = np.isfinite(columns[x])
    order = np.argsort(columns[x][kept], kind="stable")
    return RunLog(run, {name: v[kept][order] for name, v in columns.items()}, x)


def check_window(window: int) -> int:
    """The moving average's window in episodes, a whole number at least 1."""
    if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 1:
        raise PlotInputError("smooth", f"must be a whole number at least 1, got {window!r}")
    return int(window)


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """The mean of every ``window`` consecutive values: ``len(values) - window + 1`` of them.

    Element i is the mean of values i .. i + window - 1, so it belongs at the last of them: the
    curve at an episode uses only what the run had done by then, and always ``window`` episodes.
    """
    window = check_window(window)
    values = np.asarray(values, dtype=np.float64)
    if window > len(values):
        return np.zeros(0)
    return np.convolve(values, np.full(window, 1.0 / window), mode="valid")


def final_value(run: RunLog, metric: str, window: int) -> float:
    """The mean of ``metric`` over the run's last ``window`` episodes (all, if fewer)."""
    return float(np.mean(run.curve(metric)[1][-check_window(window) :]))


def frames_to_reach(run: RunLog, metric: str, target: float, window: int) -> int | None:
    """The frames at which the moving average of ``metric`` over ``window`` episodes first
    reaches ``target`` (None: it never does, or the run has fewer episodes than ``window``)."""
    reached = first_reach(*run.smoothed(metric, check_window(window)), target)
    return None if reached is None else int(reached)


def first_reach(frames: np.ndarray, values: np.ndarray, target: float) -> float | None:
    """The frames of the first value at or above ``target`` (None: none is)."""
    reached = np.flatnonzero(values >= target)
    return float(frames[reached[0]]) if reached.size else None


def mean_curve(
    logs: Sequence[RunLog], metric: str, windows: Sequence[int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """The runs' moving averages averaged across runs (seeds): (frames, mean, lowest, highest)
    at ``MEAN_GRID_POINTS`` frames spanning the frames all of them cover, each run's average
    interpolated there; None when they cover no frames together."""
    curves = [log.smoothed(metric, w) for log, w in zip(logs, windows, strict=True)]
    if any(not len(frames) for frames, _ in curves):
        return None
    lo, hi = max(f[0] for f, _ in curves), min(f[-1] for f, _ in curves)
    if lo >= hi:
        return None
    grid = np.linspace(lo, hi, MEAN_GRID_POINTS)
    values = np.array([np.interp(grid, frames, mean) for frames, mean in curves])
    return grid, values.mean(axis=0), values.min(axis=0), values.max(axis=0)


def default_window(episodes: int) -> int:
    """A tenth of the episodes up to 50, and a hundredth beyond 5,000 episodes.

    Short runs keep a line that follows them; long ones still get a hundred windows across the
    figure, each long enough to read a trend through the episodes' noise.
    """
    return max(1, min(episodes // 10, MAX_SHORT_RUN_WINDOW_EPISODES), episodes // 100)


def prepare(
    runs: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    metrics: Sequence[str] = DEFAULT_METRICS,
    smooth: int | None = None,
    labels: Sequence[str] | None = None,
    mean: bool = False,
    x: str = "frames",
) -> PlotRequest:
    """Checks every input and reads the runs; nothing is written. With ``mean``, the runs that
    share a label (the seeds of one configuration) are drawn as one curve: the mean of their
    moving averages over the frames they all cover, in a band from the lowest to the highest.

    Raises:
        PlotInputError: naming the parameter at fault.
    """
    out = Path(out)
    if out.suffix.lower() != ".png":
        raise PlotInputError("out", f"'{out}' must be a .png file (the .svg goes beside it)")
    if out.is_dir():
        raise PlotInputError("out", f"'{out}' is a folder: give the .png file to write")
    if isinstance(runs, str | os.PathLike) or not runs:
        raise PlotInputError("runs", "give at least one run folder")
    if isinstance(labels, str):
        raise PlotInputError("labels", f"give a sequence of labels, one per run, not {labels!r}")
    if labels is not None:
        labels = tuple(labels)
        if len(labels) != len(runs):
            raise PlotInputError(
                "labels", f"give as many labels as runs ({len(runs)}), got {len(labels)}"
            )
    if smooth is not None:
        smooth = check_window(smooth)
    if isinstance(metrics, str) or not metrics:
        raise PlotInputError("metrics", "give at least one metric, e.g. return")
    metrics = tuple(metrics)
    twice = sorted({m for m in metrics if metrics.count(m) > 1})
    if twice:
        raise PlotInputError("metrics", f"'{twice[0]}' is given twice")
    logs = tuple(read_run(run, x) for run in runs)
    for log in logs:
        unknown = [m for m in metrics if m not in log.metrics]
        if unknown:
            raise PlotInputError(
                "metrics",
                f"'{unknown[0]}' is not a numeric column of {log.path / 'episodes.csv'}: "
                f"choose among {', '.join(log.metrics)}",
            )
    if labels is None:
        labels = tuple(log.path.name for log in logs)
        if len(set(labels)) < len(labels):  # runs/a/k5 and runs/b/k5: whole paths differ
            labels = tuple(str(log.path) for log in logs)
    counts = [min(len(log.curve(m)[1]) for m in metrics) for log in logs]
    if smooth is None:
        windows = tuple(default_window(n) for n in counts)
    else:
        episodes, shortest = min(zip(counts, logs, strict=True), key=lambda c: c[0])
        if smooth > episodes:
            raise PlotInputError(
                "smooth",
                f"{smooth} episodes is more than run '{shortest.path}' has ({episodes}): "
                f"give at most {episodes}",
            )
        windows = (smooth,) * len(logs)
    request = PlotRequest(logs, labels, metrics, windows, out, mean, x)
    if mean:
        groups = request.groups()
        if len(groups) == len(logs):
            raise PlotInputError("labels", "the mean is over runs that share a label: no two "
                                 "runs share one")  # fmt: skip
        for label, members in groups:
            for metric in metrics:
                if mean_curve([logs[i] for i in members], metric,
                              [windows[i] for i in members]) is None:  # fmt: skip
                    raise PlotInputError(
                        "runs", f"the runs labelled '{label}' cover no frames together once "
                        f"smoothed ({metric}): {', '.join(str(logs[i].path) for i in members)}"
                    )  # fmt: skip
    return request


def _colours(n: int) -> list:
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    return list(colormaps["turbo"](np.linspace(0.05, 0.95, n)))


def legend_columns(labels: Sequence[str], width_chars: int = 110) -> int:
    """The legend's columns, at most 4: as many as fit the figure's width side by side, a
    column being as wide as the longest label (and its line's handle)."""
    widest = max((len(label) for label in labels), default=0) + 6
    return max(1, min(len(labels), 4, width_chars // widest))


def draw(request: PlotRequest) -> list[Path]:
    """Draws the request's figure and writes it as PNG and SVG; returns their paths.

    Both are drawn in memory first and each is written atomically, so a failure while drawing
    leaves no file and a reader never sees half of one.
    """
    from matplotlib import ticker
    from matplotlib.figure import Figure  # no pyplot: no display, no global figure state

    panels = len(request.metrics)
    fig = Figure(figsize=(PANEL_SIZE_IN[0], PANEL_SIZE_IN[1] * panels), layout="constrained")
    axes = fig.subplots(panels, 1, sharex=True, squeeze=False)[:, 0]
    groups = request.groups()
    colours = _colours(len(groups))
    windows = set(request.windows_episodes)
    x_label, scale = X_AXES[request.x]
    for ax, metric in zip(axes, request.metrics, strict=True):
        for g, (label, members) in enumerate(groups):
            logs = [request.logs[i] for i in members]
            group_windows = [request.windows_episodes[i] for i in members]
            values = np.concatenate([log.curve(metric)[1] for log in logs])
            # Raster points keep the SVG small with thousands of episodes; the curves stay vector.
            # Fainter the more points there are, so that a dense run hides neither the others
            # nor where its own points crowd (discrete metrics such as kills pile up).
            alpha = float(np.clip(POINTS_PER_OPAQUE_SPOT / max(len(values), 1), 0.03, 0.4))
            for log in logs:
                xs, ys = log.curve(metric)
                ax.scatter(xs * scale, ys, s=7, color=colours[g], alpha=alpha, linewidths=0,
                           rasterized=True, zorder=1)  # fmt: skip
            if len(windows) > 1:
                label = f"{label} ({'/'.join(str(w) for w in dict.fromkeys(group_windows))})"
            if request.mean:
                frames, mean, lowest, highest = mean_curve(logs, metric, group_windows)
                ax.fill_between(frames * scale, lowest, highest, color=colours[g], alpha=0.18,
                                linewidth=0, zorder=2)  # fmt: skip
                curve = (frames, mean)
                label = f"{label}, mean of {len(logs)}"
            else:
                curve = logs[0].smoothed(metric, group_windows[0])
            (line,) = ax.plot(curve[0] * scale, curve[1], color=colours[g], linewidth=1.6,
                              label=label, zorder=3)  # fmt: skip
            line.set_gid(f"curve-{metric}-{g}")
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(x_label)
    if request.x == "frames":
        axes[-1].xaxis.set_major_formatter(ticker.EngFormatter(sep=""))
    window = next(iter(windows)) if len(windows) == 1 else "(N)"  # then each label says its N
    title = f"lines: mean of the last {window} episodes; points: episodes"
    if request.mean:
        title = (f"lines: the mean over runs of each run's mean of the last {window} episodes, "
                 "shaded from the lowest run to the highest; points: episodes")  # fmt: skip
    # Above the panels, so that it never hides a curve (and costs no search among the points).
    fig.legend(
        handles=axes[0].get_lines(),
        loc="outside upper center",
        ncols=legend_columns([line.get_label() for line in axes[0].get_lines()]),
        fontsize="small",
        title=title,
        title_fontsize="small",
        frameon=False,
    )
    kinds = [p.suffix[1:] for p in request.paths]
    return save_figure(fig, request.paths[0], kinds, DPI)


def plot_runs(
    runs: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    metrics: Sequence[str] = DEFAULT_METRICS,
    smooth: int | None = None,
    labels: Sequence[str] | None = None,
    mean: bool = False,
    x: str = "frames",
) -> list[Path]:
    """Learning curves of ``runs`` on one figure, one panel per metric, one colour per run (or,
    with ``mean``, per label: the runs that share it averaged).

    Args:
        runs: training run folders, each with an episodes.csv.
        out: the PNG to write; an SVG of the same stem is written beside it.
        metrics: numeric columns of episodes.csv, one panel each (default return and kills).
        smooth: episodes in the moving average, at most the shortest run's (default per run:
            ``default_window`` of its episodes).
        labels: the legend's name of each run (default its folder's name).
        mean: draw the runs that share a label as one curve, the mean of their moving averages
            over the frames they all cover, shaded from the lowest run to the highest.
        x: what the curves are drawn against: "frames", or "wall_s" (the run's wall time, in
            minutes on the axis: learning per CPU-hour).

    Returns:
        The PNG's and the SVG's paths.

    Raises:
        PlotInputError: bad input, naming the parameter; nothing is written.
    """
    return draw(prepare(runs, out, metrics, smooth, labels, mean, x))
