"""Chooses MuJoCo's offscreen GL backend before mujoco is imported: EGL unless the user set one."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
# Mesa's software rasteriser spawns one thread per core by default; pinned single-core
# processes run faster without them (DESIGN.md section 7). Users may override.
os.environ.setdefault("LP_NUM_THREADS", "0")

SYSTEM_PACKAGES_HINT = (
    "offscreen rendering needs an OpenGL backend: on Debian/Ubuntu install "
    "'libegl1 libgl1-mesa-dri' (MUJOCO_GL=egl, the default) or 'libosmesa6' and set "
    "MUJOCO_GL=osmesa"
)

try:
    # mujoco loads the GL backend on import; a backend whose libraries are missing can make
    # that import fail with an obscure error, so say here what to install.
    import mujoco  # noqa: F401
except ModuleNotFoundError:
    raise
except Exception as e:
    raise ImportError(
        f"importing mujoco with MUJOCO_GL={os.environ['MUJOCO_GL']!r} failed ({e!r}); "
        f"{SYSTEM_PACKAGES_HINT}"
    ) from e
