"""Offscreen rendering: first-person cameras with a fast profile, and a pretty one for videos."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from hpsp.platform.glsetup import SYSTEM_PACKAGES_HINT
from hpsp.platform.world.body import GROUP_HITZONE, GROUP_VISUAL
from hpsp.platform.world.compile import World


@dataclass(frozen=True)
class RenderProfile:
    """Render quality settings. Shadows and multisampling cost 10-40x on software GL."""

    name: str
    shadowsize: int
    offsamples: int
    numquads: int
    numslices: int  # tessellation of spheres and capsules: the bodies are most of the cost
    numstacks: int
    shadows: bool
    reflections: bool
    # "nearest": the nearest texel of the nearest mipmap level (about an eighth off a software
    # GL frame at 84x84); "trilinear": MuJoCo's default blend of texels and levels.
    texture_filter: str = "trilinear"


FAST = RenderProfile(
    "fast",
    shadowsize=0,
    offsamples=0,
    numquads=1,
    numslices=8,
    numstacks=4,
    shadows=False,
    reflections=False,
    texture_filter="nearest",
)
PRETTY = RenderProfile(
    "pretty",
    shadowsize=2048,
    offsamples=4,
    numquads=4,
    numslices=28,
    numstacks=16,
    shadows=True,
    reflections=True,
)
PROFILES = {p.name: p for p in (FAST, PRETTY)}


class RenderError(RuntimeError):
    """No offscreen GL backend could be started."""


def make_renderer(
    model: mujoco.MjModel, width: int, height: int, profile: RenderProfile = FAST
) -> mujoco.Renderer:
    """A mujoco.Renderer whose GL context was created with the profile's quality settings."""
    for name, value in (("width", width), ("height", height)):
        if not isinstance(value, int) or not 8 <= value <= 4096:
            raise ValueError(f"{name} must be an integer in [8, 4096], got {value!r}")
    q = model.vis.quality
    fields = ("shadowsize", "offsamples", "numquads", "numslices", "numstacks")
    saved = [getattr(q, f) for f in fields]
    for f in fields:  # read when the GL context is made
        setattr(q, f, getattr(profile, f))
    g = model.vis.global_
    g.offwidth, g.offheight = max(g.offwidth, width), max(g.offheight, height)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # the GL backends raise a variety of errors
        raise RenderError(
            f"{SYSTEM_PACKAGES_HINT}; import hpsp before mujoco so MUJOCO_GL defaults to egl "
            f"(starting the renderer failed: {e})"
        ) from e
    finally:
        for f, v in zip(fields, saved, strict=True):
            setattr(q, f, v)
    if profile.texture_filter == "nearest":
        _nearest_texels(renderer)
    return renderer


def _nearest_texels(renderer: mujoco.Renderer) -> None:
    """Sets the renderer's 2D textures to sample the nearest texel of the nearest mipmap."""
    ctx = getattr(renderer, "_mjr_context", None)  # MuJoCo's context, current after creation
    if ctx is None or not ctx.ntexture:
        return
    from OpenGL import GL  # PyOpenGL, which mujoco's EGL and OSMesa backends use

    for k in range(ctx.ntexture):
        if ctx.textureType[k] != mujoco.mjtTexture.mjTEXTURE_2D:
            continue
        GL.glBindTexture(GL.GL_TEXTURE_2D, int(ctx.texture[k]))
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_NEAREST_MIPMAP_NEAREST)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MAG_FILTER, GL.GL_NEAREST)


def scene_option() -> mujoco.MjvOption:
    """Shows visual geometry and bodies; hides collision boxes, colliders and sites."""
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = 0
    opt.geomgroup[GROUP_HITZONE] = 1
    opt.geomgroup[GROUP_VISUAL] = 1
    opt.sitegroup[:] = 0  # muzzles and the like: markers, not things anyone sees
    return opt


class BodyCulling:
    """Leaves out of a first-person frame the bodies that lie wholly outside its view.

    Each draw costs software GL about as much as its pixels do, so bodies behind or beside the
    camera are taken out of the scene (their geoms' alpha set to 0, which ``mjv_updateScene``
    skips) while it is built, then put back: the image is the same. A body is kept unless the
    sphere round all its visible geoms is outside the view frustum; of the observer's own body,
    each geom outside it is left out, and its head, which holds the camera, is never drawn.
    """

    def __init__(self, world: World):
        m = world.model
        per_agent = world.shown_geoms()
        width = max((len(g) for g in per_agent), default=0)
        # (agents, geoms), padded with each agent's first geom so the arrays stay rectangular.
        self.geoms = np.array(
            [np.resize(g, width) if len(g) else np.zeros(width, int) for g in per_agent], int
        ).reshape(len(per_agent), width)
        self.rbound = m.geom_rbound[self.geoms]
        self.alpha = m.geom_rgba[self.geoms, 3].copy()
        self.heads = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{a.name}/head") for a in world.agents]
        )
        self.cameras = [a.camera_id for a in world.agents]
        self.model = m

    def hide(self, data: mujoco.MjData, observer: int, aspect: float) -> None:
        """Sets alpha 0 on what the observer's camera cannot show (``show`` undoes it)."""
        m, camera = self.model, self.cameras[observer]
        tan_v = math.tan(math.radians(m.cam_fovy[camera]) / 2)
        _hide_outside_view(
            m.geom_rgba, data.geom_xpos, self.geoms, self.rbound, data.cam_xpos[camera],
            data.cam_xmat[camera], tan_v, tan_v * aspect, observer, self.heads[observer],
        )  # fmt: skip

    def show(self) -> None:
        _set_alpha(self.model.geom_rgba, self.geoms, self.alpha)


@njit(cache=True)
def _outside(c, radius, eye, cam_mat, tan_h, tan_v):
    """Whether a sphere lies wholly outside the view frustum (behind it or past a side)."""
    r = c - eye
    # local = R^T (c - eye), R row-major; cameras look along -z.
    lx = cam_mat[0] * r[0] + cam_mat[3] * r[1] + cam_mat[6] * r[2]
    ly = cam_mat[1] * r[0] + cam_mat[4] * r[1] + cam_mat[7] * r[2]
    depth = -(cam_mat[2] * r[0] + cam_mat[5] * r[1] + cam_mat[8] * r[2])
    return (
        depth < -radius
        or abs(lx) - depth * tan_h > radius * math.sqrt(1.0 + tan_h * tan_h)
        or abs(ly) - depth * tan_v > radius * math.sqrt(1.0 + tan_v * tan_v)
    )


@njit(cache=True)
def _set_alpha(rgba, geoms, alpha):
    for a in range(geoms.shape[0]):
        for k in range(geoms.shape[1]):
            rgba[geoms[a, k], 3] = alpha[a, k]


@njit(cache=True)
def _hide_outside_view(rgba, geom_xpos, geoms, rbound, eye, cam_mat, tan_v, tan_h, observer, head):
    """Sets alpha 0 on what lies outside the view: whole bodies, judged by the sphere round all
    their visible geoms, and the observer's own geoms one by one; and on the observer's head."""
    out = _outside_view(geom_xpos, geoms, rbound, eye, cam_mat, tan_v, tan_h, observer)
    for a in range(geoms.shape[0]):
        for k in range(geoms.shape[1]):
            if out[a, k]:
                rgba[geoms[a, k], 3] = 0.0
    rgba[head, 3] = 0.0


@njit(cache=True)
def _outside_view(geom_xpos, geoms, rbound, eye, cam_mat, tan_v, tan_h, observer):
    """(agents, geoms) mask of what lies outside the view: whole bodies, judged by the sphere
    round all their visible geoms, and the observer's own geoms one by one."""
    n, g = geoms.shape
    out = np.zeros((n, g), dtype=np.bool_)
    for a in range(n):
        if g == 0:
            continue
        if a == observer:
            for k in range(g):
                out[a, k] = _outside(
                    geom_xpos[geoms[a, k]], rbound[a, k], eye, cam_mat, tan_h, tan_v
                )
            continue
        c = np.zeros(3)
        for k in range(g):
            c += geom_xpos[geoms[a, k]]
        c /= g
        radius = 0.0
        for k in range(g):
            p = geom_xpos[geoms[a, k]]
            d = math.sqrt((p[0] - c[0]) ** 2 + (p[1] - c[1]) ** 2 + (p[2] - c[2]) ** 2)
            radius = max(radius, d + rbound[a, k])
        if _outside(c, radius, eye, cam_mat, tan_h, tan_v):
            out[a, :] = True
    return out


class Camera:
    """Renders a World's cameras (agents' eyes or a free view) into RGB (and depth) arrays."""

    def __init__(
        self, world: World, width: int = 84, height: int = 84, profile: RenderProfile = FAST
    ):
        self.world = world
        self.profile = profile
        self.renderer = make_renderer(world.model, width, height, profile)
        self.option = scene_option()
        self.aspect = width / height
        self.culling = BodyCulling(world)
        self._depth: mujoco.Renderer | None = None
        flags = self.renderer.scene.flags  # kept by the scene from frame to frame
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = profile.shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = profile.reflections
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        # Each agent's eye as a fixed camera, made once; the image buffer, reused.
        self._eyes = []
        for a in world.agents:
            cam = mujoco.MjvCamera()
            cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, a.camera_id
            self._eyes.append(cam)
        self._pixels = np.empty((height, width, 3), dtype=np.uint8)

    def _scene(self, data: mujoco.MjData, camera) -> None:
        if isinstance(camera, mujoco.MjvCamera):
            mujoco.mjv_updateScene(
                self.world.model, data, self.option, None, camera,
                mujoco.mjtCatBit.mjCAT_ALL, self.renderer.scene,
            )  # fmt: skip
        else:
            self.renderer.update_scene(data, camera=camera, scene_option=self.option)

    def _rgb(self) -> np.ndarray:
        """The scene as RGB: MuJoCo's render and read-back without the wrapper's per-call work
        (the wrapper itself where its internals differ)."""
        r = self.renderer
        ctx, rect = getattr(r, "_mjr_context", None), getattr(r, "_rect", None)
        gl = getattr(r, "_gl_context", None)
        if ctx is None or rect is None or gl is None:
            return r.render()
        gl.make_current()
        mujoco.mjr_render(rect, r.scene, ctx)
        mujoco.mjr_readPixels(self._pixels, None, rect, ctx)
        return self._pixels[::-1].copy()  # GL rows run bottom-up

    def _eye_scene(self, data: mujoco.MjData, agent: int) -> None:
        self.culling.hide(data, agent, self.aspect)
        try:
            self._scene(data, self._eyes[agent])
        finally:
            self.culling.show()

    def first_person(self, data: mujoco.MjData, agent: int) -> np.ndarray:
        """The agent's eye view as uint8 (H, W, 3)."""
        self._eye_scene(data, agent)
        return self._rgb()

    def depth(self, data: mujoco.MjData, agent: int) -> np.ndarray:
        """The agent's eye depth in metres as float32 (H, W), from the GL depth buffer."""
        self._eye_scene(data, agent)
        self.renderer.enable_depth_rendering()
        try:
            return self.renderer.render().astype(np.float32)
        finally:
            self.renderer.disable_depth_rendering()

    def view(self, data: mujoco.MjData, camera: mujoco.MjvCamera) -> np.ndarray:
        """A free (third-person) view."""
        self._scene(data, camera)
        return self._rgb()

    def close(self) -> None:
        self.renderer.close()


def overview_camera(
    world: World,
    lookat=None,
    distance: float | None = None,
    azimuth: float = 135.0,
    elevation: float = -45.0,
) -> mujoco.MjvCamera:
    """A free camera looking down on the world (or on ``lookat``)."""
    cam = mujoco.MjvCamera()
    x0, y0, x1, y1 = world.plan.bounds
    cam.lookat[:] = lookat if lookat is not None else ((x0 + x1) / 2, (y0 + y1) / 2, 0.0)
    cam.distance = distance or 1.2 * max(x1 - x0, y1 - y0)
    cam.azimuth, cam.elevation = azimuth, elevation
    return cam
