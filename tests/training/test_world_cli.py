"""The hpsp command line, run as a user would: through a subprocess."""

import json
import subprocess
import sys

import mujoco
import pytest
import trimesh

from hpsp.platform.world.plan import Plan

SLOW = pytest.mark.slow  # a case make test-quick leaves out


def hpsp(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], cwd=cwd, capture_output=True, text=True
    )


@pytest.mark.parametrize(
    "args",
    [[], pytest.param(["world"], marks=SLOW), pytest.param(["world", "build"], marks=SLOW),
     pytest.param(["demo"], marks=SLOW)],
)  # fmt: skip
def test_every_command_has_help(args):
    out = hpsp(*args, "--help")
    assert out.returncode == 0 and "usage: hpsp" in out.stdout


def test_world_build_writes_everything_a_user_needs(tmp_path):
    out = hpsp(
        "world",
        "build",
        "--kind",
        "building",
        "--seed",
        "4",
        "--floors",
        "2",
        "--out",
        str(tmp_path),
    )
    assert out.returncode == 0, out.stderr
    assert "python -m mujoco.viewer --mjcf" in out.stdout and "building seed 4" in out.stdout
    xml = tmp_path / "building_4.xml"
    model = mujoco.MjModel.from_xml_path(str(xml))
    assert model.nbody > 1 and model.ntex >= 5
    plan = Plan.from_dict(json.loads((tmp_path / "building_4_plan.json").read_text()))
    assert plan.floors == 2 and plan.seed == 4
    for k in range(2):
        png = (tmp_path / f"building_4_floor{k}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
    glb = trimesh.load(tmp_path / "building_4.glb")
    assert {"concrete", "glass"} <= set(glb.geometry)
    assert glb.bounds[1][2] == pytest.approx(2 * plan.floor_height, abs=1e-6)
    assert not list(tmp_path.glob("*.tmp")), "no temporary files left behind"


def test_arena_build(tmp_path):
    out = hpsp(
        "world",
        "build",
        "--kind",
        "arena",
        "--seed",
        "2",
        "--agents",
        "4",
        "--out",
        str(tmp_path),
        "--no-glb",
    )
    assert out.returncode == 0, out.stderr
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "arena_2.xml"))
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "agent_3") >= 0
    assert not (tmp_path / "arena_2.glb").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--floors", "9"], "floors must be in [1, 8], got 9"),
        pytest.param(
            ["--door-density", "1.5"], "door_density must be in [0.0, 1.0], got 1.5", marks=SLOW
        ),
        pytest.param(
            ["--footprint", "200,16"], "footprint width must be in [16.0, 60.0]", marks=SLOW
        ),
        (["--agents", "99"], "parameter 'agents' must be in [0, 32]"),
        pytest.param(
            ["--pillars", "3"],
            "--pillars is a parameter of the arena, not of the building",
            marks=SLOW,
        ),
    ],
)
def test_bad_values_are_refused_without_a_traceback_and_write_nothing(tmp_path, args, message):
    out_dir = tmp_path / "out"
    out = hpsp("world", "build", "--out", str(out_dir), *args)
    assert out.returncode == 2
    assert message in out.stderr and "Traceback" not in out.stderr
    assert not out_dir.exists()


@pytest.mark.slow
def test_demo_runs_building_clearance_writes_both_worlds_and_says_where(tmp_path):
    out = hpsp("demo", "--out", str(tmp_path / "demo"), "--episodes", "2")
    assert out.returncode == 0, out.stderr
    assert f"demo outputs are in {tmp_path / 'demo'}" in out.stdout
    assert "episode 0 (seed 0)" in out.stdout and "summary over 2 episodes" in out.stdout
    run_dir = tmp_path / "demo" / "building-clearance"
    results = json.loads((run_dir / "results.json").read_text())
    assert results["policies"]["blue_0"] == "fsm-clearer"
    assert results["policies"]["red_0"] == "fsm-defender"
    assert len(results["episodes"]) == 2
    assert (run_dir / "episodes.csv").read_text().count("\n") == 1 + 2 * 4
    film, still = run_dir / "clearance_seed0.mp4", run_dir / "clearance_seed0.png"
    assert film.stat().st_size > 10_000 and f"video: {film}" in out.stdout
    assert (
        still.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"a frame of it: {still}" in out.stdout
    )
    for kind in ("building", "arena"):
        assert (tmp_path / "demo" / kind / f"{kind}_0.xml").exists()
        assert (tmp_path / "demo" / kind / f"{kind}_first_person.png").exists()
