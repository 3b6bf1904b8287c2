"""The repository layout: our platform/ folder must never shadow the standard library's."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_platform_has_no_init():
    assert (ROOT / "platform").is_dir()
    assert not (ROOT / "platform" / "__init__.py").exists()


def test_stdlib_platform_still_answers_from_the_root():
    out = subprocess.run(
        [sys.executable, "-c", "import platform, uuid; print(platform.system())"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() in ("Linux", "Darwin", "Windows")


def test_python_m_pytest_runs_from_the_root():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "tests/platform/world/test_materials.py",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert " passed" in out.stdout


def test_hpsp_package_maps_onto_the_folders():
    import hpsp.agents
    import hpsp.platform.world
    import hpsp.training

    assert Path(hpsp.platform.world.__file__).parent == ROOT / "platform" / "world"
    assert Path(hpsp.agents.__file__).parent == ROOT / "agents"
    assert Path(hpsp.training.__file__).parent == ROOT / "training"
