"""Playing episodes (``hpsp run``): a scenario with a policy in every slot, its summary with
95% intervals, JSON, CSV and a figure, and optionally videos and trails of its first episodes.

``play(PlaySpec(...))`` is the job.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

from hpsp.platform.world.validation import Check, Where, validate_fields
from hpsp.training.specs import (
    LOCAL,
    POSITIONAL,
    SCENARIO_HELP,
    SLOTS_HELP,
    Arg,
    Backend,
    SpecError,
    output_folder,
)

if TYPE_CHECKING:
    from collections.abc import Callable

    from hpsp.platform.env.scenario import Scenario
    from hpsp.training.evaluation import Episode

SEED = Annotated[int, Check(0, 2**31 - 1), "seed of the first episode"]
WORKERS = Annotated[int, Check(1, 256), "processes to play episodes in; the results do not "
                    "depend on it"]  # fmt: skip
TIME_LIMIT = (
    Annotated[
        float,
        Check(0.0, 36_000.0, low_open=True),
        "the episodes' time limit, seconds (none: the scenario's)",
    ]
    | None
)
SLOTS = Annotated[dict[str, str], Arg(metavar="SLOT=POLICY"), SLOTS_HELP]
VIDEO_SIZE = Annotated[str, Arg(metavar="WIDTHxHEIGHT"), "frame size, even"]


@dataclass(frozen=True)
class PlaySpec:
    """Episodes ``seed .. seed + episodes - 1`` of a scenario, its slots' policies given."""

    scenario: Annotated[str, POSITIONAL, SCENARIO_HELP]
    slots: SLOTS = field(default_factory=dict)
    episodes: Annotated[int, Check(1, 1_000_000), "episodes to play"] = 5
    seed: SEED = 0
    workers: WORKERS = 1
    time_limit_s: TIME_LIMIT = None
    out: Annotated[Path, Arg(metavar="DIR"),
                   "output folder (none: runs/run/SCENARIO)"] | None = None  # fmt: skip
    video: Annotated[Path, Arg(metavar="DIR"), "film the first episodes into DIR"] | None = None
    video_episodes: Annotated[int, Check(1, 10_000), "episodes to film"] = 1
    video_follow: (
        Annotated[str, Arg(metavar="SLOT"), "the slot to film (none: the first)"] | None
    ) = None
    video_size: VIDEO_SIZE = "640x360"
    trails: Annotated[Path, Arg(metavar="DIR"),
                      "draw every agent's path and each kill on the floor plans, per episode, "
                      "into DIR"] | None = None  # fmt: skip

    def __post_init__(self):
        validate_fields(self, Where("PlaySpec"))
        if self.video is not None and self.video_episodes > self.episodes:
            raise SpecError("video_episodes", f"films at most the {self.episodes} episodes played")


def play(
    spec: PlaySpec,
    backend: Backend = LOCAL,
    progress: bool = True,
    on_episode: Callable[[Episode], None] | None = None,
    say: Callable[[str], None] = lambda _: None,
) -> dict[str, Any]:
    """Plays ``spec``'s episodes, writes ``results.json``, ``episodes.csv`` and ``summary.png``
    to its folder, then films and draws what it asks for.

    Every input is checked and the folders created before the first episode, so a bad one
    costs nothing; then ``say`` is told what is played. The videos and trails play their
    episodes again, with the same seeds and layouts: an episode does not depend on who plays
    it.

    Returns:
        ``scenario``, ``summary``, the paths written (``results``, ``episodes``, ``figure``,
        ``videos``: [{path, outcome, time_s}], ``trails``) and ``replayed_differently`` (the
        episodes whose trails show a replay that played otherwise).

    Raises:
        SpecError: a bad input, naming the field; nothing is written.
    """
    from hpsp.training import evaluation as ev
    from hpsp.training.figures import run_summaries, summary_figure
    from hpsp.training.progress import progress_bar
    from hpsp.training.videos import check_follow, parse_size, render_episodes

    s = ev.prepare(spec.scenario, spec.slots, spec.time_limit_s)
    size = parse_size(spec.video_size, "video_size")
    video = follow = trails = None
    if spec.video is not None:
        follow = check_follow(s, spec.video_follow, "video_follow")
        video = output_folder(spec.video, "video")
    if spec.trails is not None:
        if s.world == "vizdoom":
            raise SpecError("trails", f"{s.name} runs in ViZDoom, which has no floor plan to draw")
        trails = output_folder(spec.trails, "trails")
    out = output_folder(spec.out if spec.out is not None else Path("runs/run") / s.name)
    backend.start()
    say(
        f"{s.name}: {spec.episodes} episodes from seed {spec.seed}, time limit {s.time_limit_s:g} s"
    )
    bar = progress_bar(total=spec.episodes, unit="episode", progress=progress, leave=False)

    def finished(e: ev.Episode) -> None:
        bar.update(1)
        if on_episode is not None:
            on_episode(e)

    played = ev.run_episodes(s, spec.episodes, spec.seed, spec.workers, on_episode=finished,
                             backend=backend.backend)  # fmt: skip
    bar.close()
    summary = ev.summarise(played)
    header = {
        "scenario": s.name,
        "seed": spec.seed,
        "episodes_run": spec.episodes,
        "time_limit_s": s.time_limit_s,
        "policies": {name: slot.policy for name, slot in s.slot_specs()},
    }
    title = f"{s.name}: {spec.episodes} episodes"
    result: dict[str, Any] = {
        "scenario": s,
        "summary": summary,
        "results": ev.write_json(out / "results.json", header, played, summary),
        "episodes": ev.write_csv(out / "episodes.csv", played),
        "figure": summary_figure(run_summaries(summary), out / "summary.png", title),
        "videos": [],
        "trails": [],
        "replayed_differently": [],
    }
    if video is not None:
        jobs = [(k, spec.seed + k, video / f"episode{k}_seed{spec.seed + k}.mp4")
                for k in range(spec.video_episodes)]  # fmt: skip
        result["videos"] = render_episodes(s, follow, jobs, size, progress=progress)
    if trails is not None:
        result["trails"], result["replayed_differently"] = draw_trails(s, played, spec.seed, trails)
    return result


def draw_trails(s: Scenario, played: list, seed: int, out: Path) -> tuple[list[Path], list[int]]:
    """Plays the run's episodes again, keeping every agent's path, and draws each on the floor
    plans (``<out>/episode<K>_floor<F>.png``); returns the files and the episodes that played
    differently the second time (their trails show the replay)."""
    import cv2

    from hpsp.platform.env.backend import make_backend
    from hpsp.platform.fileio import atomic_write_bytes
    from hpsp.platform.video.trails import TrackRecorder, trail_images
    from hpsp.training.evaluation import play_episode

    match = make_backend(s)
    tracks = TrackRecorder(match)
    written, differently = [], []
    try:
        for k, first in enumerate(played):
            if play_episode(match, k, seed + k) != first:
                differently.append(k)
            images = trail_images(match.plan, tracks.tracks, match.team_ids, match.slot_names)
            for floor, img in images.items():
                ok, png = cv2.imencode(".png", img)
                if not ok:
                    raise RuntimeError(f"could not encode the trails of floor {floor}")
                path = out / f"episode{k}_floor{floor}.png"
                written.append(atomic_write_bytes(path, png.tobytes()))
    finally:
        match.close()
    return written, differently
