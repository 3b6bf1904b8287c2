"""``hpsp run``: episodes of a scenario with any mix of policies; tables, summary, JSON and CSV."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hpsp.platform.video import FRAME_SIZE
from hpsp.training.commands import UsageError, check_number, output_dir, refused_as
from hpsp.training.videos import DEFAULT_SIZE, check_follow, parse_size, render_episodes

if TYPE_CHECKING:
    from hpsp.platform.env.scenario import Scenario

SLOT_HELP = (
    "SLOT=POLICY: drive a slot (blue_0) or a slot group (red) with a policy: fsm, fsm:hard, "
    "fsm-clearer, fsm-defender:easy, scripted, random, idle, ... (repeatable)"
)


def add_backend_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--backend`` and ``--address``, the same for run, compare and train."""
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help=f"where {what} run: local processes (default) or Ray actors "
                   "(pip install 'hpsp[ray]')")  # fmt: skip
    p.add_argument("--address", default=None, metavar="auto|HOST:PORT",
                   help="with --backend ray: the cluster to join (default: start one on this "
                   "machine, listening on loopback only, no dashboard)")  # fmt: skip


def start_backend(backend: str, address: str | None) -> None:
    """Connects to Ray for ``--backend ray`` before any work, so that a missing install or a
    cluster that is not there costs nothing.

    Raises:
        UsageError: ``--address`` without ``--backend ray``, Ray not installed, a malformed
            address, or no cluster there.
    """
    if backend != "ray":
        if address is not None:
            raise UsageError("--address: give it with --backend ray")
        return
    from hpsp.platform.env.remote import init_ray, require_ray

    with refused_as("--backend ray", ImportError):
        require_ray()
    with refused_as("--address", ValueError, ConnectionError):
        init_ray(address)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run episodes of a scenario with any mix of policies and summarise them",
        description="Runs episodes of a scenario (seeds SEED, SEED+1, ...) with the policies "
        "given per slot, prints a table per episode and a summary with 95% confidence "
        "intervals, and writes episodes.csv and results.json. 'fsm' is a defender in a slot "
        "that starts inside a room and a clearer in one that starts outside the building.",
    )
    p.add_argument("scenario", help="a shipped scenario name or the path of a .toml file")
    p.add_argument("--episodes", type=int, default=5, help="episodes to run, >= 1 (default 5)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode, >= 0")
    p.add_argument("--slot", action="append", default=[], metavar="SLOT=POLICY", help=SLOT_HELP)
    p.add_argument("--workers", type=int, default=1, help="processes to run episodes in, >= 1")
    add_backend_options(p, "the episodes")
    p.add_argument("--time-limit", type=float, default=None, help="override time_limit_s")
    p.add_argument("--out", type=Path, default=None, help="output folder (runs/run/SCENARIO)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--quiet", action="store_true", help="summary only, no per-episode tables")
    v = p.add_argument_group("videos and figures")
    v.add_argument(
        "--video", type=Path, default=None, metavar="DIR", help="film the first episodes into DIR"
    )
    v.add_argument(
        "--video-episodes", type=int, default=1, metavar="K", help="episodes to film, >= 1"
    )
    v.add_argument(
        "--video-follow", default=None, metavar="SLOT", help="the slot to film (the first)"
    )
    v.add_argument("--video-size", default=DEFAULT_SIZE, help="frame WIDTHxHEIGHT, even")
    v.add_argument(
        "--trails",
        type=Path,
        default=None,
        metavar="DIR",
        help="draw every agent's path and each kill on the floor plans, per episode, into DIR",
    )
    p.set_defaults(func=run, prog=p.prog)


def parse_slots(items: list[str]) -> dict[str, str]:
    """``["blue_0=fsm", "red=fsm:hard"]`` as ``{"blue_0": "fsm", "red": "fsm:hard"}``."""
    out = {}
    for item in items:
        slot, sep, policy = item.partition("=")
        if not sep or not slot or not policy:
            raise UsageError(f"--slot must be SLOT=POLICY (e.g. red=fsm:hard), got '{item}'")
        out[slot.strip()] = policy.strip()
    return out


def prepare(scenario: str, slots: dict[str, str], time_limit_s: float | None = None) -> Scenario:
    """The scenario with its policies, checked before anything runs.

    Every slot's policy is built once, so that an unknown slot, policy or profile is refused
    here with the names that exist. Rendering and audio mixing are turned off when no policy
    reads observations.

    Raises:
        UsageError: an unknown scenario, slot, policy or profile, or a bad time limit.
    """
    from hpsp.platform.env.policies import make_policy, policy_context
    from hpsp.platform.env.scenario import ScenarioError, load_scenario

    with refused_as(None, ScenarioError):
        load_scenario(scenario)
    overrides: dict[str, Any] = {}
    if time_limit_s is not None:
        overrides["time_limit_s"] = time_limit_s
        with refused_as("--time-limit", ScenarioError):
            load_scenario(scenario, **overrides)
    overrides["policies"] = slots
    with refused_as("--slot", ScenarioError):
        s = load_scenario(scenario, **overrides)
    reads = set()
    for name, spec in s.slot_specs():
        if spec.policy == "learned":
            continue
        ctx = policy_context(s, name)
        with refused_as("--slot", ValueError):  # make_policy's error for an unknown name
            reads.add(make_policy(spec.policy, ctx).reads)
    learned = s.learned_slots
    if learned:
        raise UsageError(
            f"slot '{learned[0]}' of scenario '{s.name}' is learned: give it a policy, e.g. "
            f"--slot {learned[0]}=fsm (slots: {s.slot_names})"
        )
    if reads == {"perception"}:
        s = load_scenario(scenario, render=False, audio=False, **overrides)
    return s


def run_scenario(
    scenario: str,
    slots: dict[str, str],
    episodes: int = 5,
    seed: int = 0,
    workers: int = 1,
    time_limit_s: float | None = None,
    out: Path | None = None,
    progress: bool = True,
    quiet: bool = False,
    video: Path | None = None,
    video_episodes: int = 1,
    video_follow: str | None = None,
    video_size: tuple[int, int] = FRAME_SIZE,
    trails: Path | None = None,
    backend: str = "local",
    address: str | None = None,
) -> dict[str, Any]:
    """Plays episodes ``seed .. seed + episodes - 1``, prints them, writes JSON, CSV and the
    summary figure (``summary.png``); optionally films the first episodes and draws trails.

    Every input is checked and ``out`` created before the first episode, so a bad one costs
    nothing.

    Args:
        scenario: a shipped scenario name or the path of a .toml file.
        slots: policy per slot or slot group (``{"blue_0": "fsm", "red": "fsm:hard"}``).
        episodes: at least 1.
        seed: seed of the first episode, at least 0.
        workers: processes to play them in, at least 1; the results do not depend on it.
        time_limit_s: overrides the scenario's time limit.
        out: output folder (default runs/run/SCENARIO).
        progress: show a progress bar.
        quiet: print the summary only, no per-episode tables.
        video: a folder to film the first ``video_episodes`` episodes into, following
            ``video_follow`` (the first slot by default) at ``video_size``.
        trails: a folder for each episode's floor plans with every path and kill drawn.
        backend: ``local`` processes or ``ray`` actors; the results do not depend on it.
        address: with ``backend="ray"``, the cluster (``auto`` or ``HOST:PORT``); None
            starts a local one.

    The videos and trails play their episodes again here, with the same seeds and layouts:
    an episode does not depend on who plays it.

    Returns:
        The summary and the paths written (``results``, ``episodes``, ``figure``, ``videos``,
        ``trails``).

    Raises:
        UsageError: a bad input, named as its command-line option; nothing is written.
    """
    from hpsp.training import evaluation as ev
    from hpsp.training.figures import run_summaries, summary_figure
    from hpsp.training.progress import progress_bar

    check_number("--episodes", episodes, 1)
    check_number("--seed", seed, 0)
    check_number("--workers", workers, 1)
    s = prepare(scenario, slots, time_limit_s)
    if video is not None:
        check_number("--video-episodes", video_episodes, 1, episodes)
        video_follow = check_follow(s, video_follow, "--video-follow")
        video = output_dir(video, "--video")
    if trails is not None:
        if s.world == "vizdoom":
            raise UsageError(f"--trails: {s.name} runs in ViZDoom, which has no floor plan to draw")
        trails = output_dir(trails, "--trails")
    out = output_dir(out if out is not None else Path("runs/run") / s.name)
    start_backend(backend, address)
    policies = {name: spec.policy for name, spec in s.slot_specs()}
    print(f"{s.name}: {episodes} episodes from seed {seed}, time limit {s.time_limit_s:g} s")
    bar = progress_bar(total=episodes, unit="episode", progress=progress, leave=False)

    def finished(e: ev.Episode) -> None:
        bar.update(1)
        if not quiet:
            bar.write(ev.episode_table(e) + "\n")

    played = ev.run_episodes(s, episodes, seed, workers, on_episode=finished, backend=backend)
    bar.close()
    summary = ev.summarise(played)
    print(ev.summary_table(summary))
    header = {
        "scenario": s.name,
        "seed": seed,
        "episodes_run": episodes,
        "time_limit_s": s.time_limit_s,
        "policies": policies,
    }
    json_path = ev.write_json(out / "results.json", header, played, summary)
    csv_path = ev.write_csv(out / "episodes.csv", played)
    figure = summary_figure(
        run_summaries(summary), out / "summary.png", f"{s.name}: {episodes} episodes"
    )
    print(f"\nresults: {json_path}\nepisodes: {csv_path}\nsummary figure: {figure}")
    result = {"summary": summary, "results": json_path, "episodes": csv_path, "figure": figure}
    if video is not None:
        jobs = [
            (k, seed + k, video / f"episode{k}_seed{seed + k}.mp4") for k in range(video_episodes)
        ]
        films = render_episodes(s, video_follow, jobs, video_size, progress=progress)
        result["videos"] = [f["path"] for f in films]
        for f in films:
            print(f"video: {f['path']} ({f['outcome']} after {f['time_s']:.2f} s)")
    if trails is not None:
        result["trails"] = draw_trails(s, played, seed, trails)
        for path in result["trails"]:
            print(f"trails: {path}")
    return result


def draw_trails(s: Scenario, played: list, seed: int, out: Path) -> list[Path]:
    """Plays the run's episodes again, keeping every agent's path, and draws each on the floor
    plans (``<out>/episode<K>_floor<F>.png``); warns if an episode played differently."""
    import cv2

    from hpsp.platform.env.backend import make_backend
    from hpsp.platform.fileio import atomic_write_bytes
    from hpsp.platform.video.trails import TrackRecorder, trail_images
    from hpsp.training.evaluation import play_episode

    match = make_backend(s)
    tracks = TrackRecorder(match)
    written = []
    try:
        for k, first in enumerate(played):
            if play_episode(match, k, seed + k) != first:
                print(f"warning: episode {k} played again differently; its trails show the replay")
            images = trail_images(match.plan, tracks.tracks, match.team_ids, match.slot_names)
            for floor, img in images.items():
                ok, png = cv2.imencode(".png", img)
                if not ok:
                    raise RuntimeError(f"could not encode the trails of floor {floor}")
                path = out / f"episode{k}_floor{floor}.png"
                written.append(atomic_write_bytes(path, png.tobytes()))
    finally:
        match.close()
    return written


def run(args: argparse.Namespace) -> int:
    run_scenario(
        args.scenario,
        parse_slots(args.slot),
        args.episodes,
        args.seed,
        args.workers,
        args.time_limit,
        args.out,
        progress=not args.no_progress,
        quiet=args.quiet,
        video=args.video,
        video_episodes=args.video_episodes,
        video_follow=args.video_follow,
        video_size=parse_size(args.video_size, "--video-size"),
        trails=args.trails,
        backend=args.backend,
        address=args.address,
    )
    return 0
