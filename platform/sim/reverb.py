"""Room reverberation: a diffuse tail whose decay follows Sabine's law for each room.

Every room of a plan that has a ceiling gets its volume V, its surfaces S and their absorption
A = sum(S_i alpha_i) from the materials table (open doorways absorb like open windows,
alpha = 1), hence RT60 = 0.161 V / A and the room constant R = A / (1 - mean alpha). A sound
heard by a listener inside such a room adds a tail of decaying noise (two decorrelated
channels) at the diffuse-field level L1 + 10 log10(16 pi / R), L1 being the source's level at
1 m; a source outside the room excites it through the path's walls and from its distance.
Rooms open to the sky (the arena, the range) have no tail.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hpsp.platform.sim.occlusion import containing_box
from hpsp.platform.world.compile import World

SABINE_S_PER_M = 0.161
MIN_RT60_S, MAX_RT60_S = 0.1, 3.0
PREDELAY_S = 0.012  # the first reflections come this long after the direct sound
NOISE_SAMPLES = 1 << 16  # the tail's noise repeats after this many samples (3 s at 22050 Hz)
TAIL_CUTOFF_HZ = 4000.0  # walls and air absorb the highs: the tail is duller than the source
PERIMETER_STEP_M = 0.5


@dataclass(frozen=True)
class RoomAcoustics:
    """The reverberation of one room (see the module docstring for the formulas)."""

    name: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    volume_m3: float
    absorption_m2: float  # A, in metric sabins
    rt60_s: float
    room_constant_m2: float  # R

    @property
    def diffuse_gain_db(self) -> float:
        """Diffuse-field level above the source's level at 1 m: 10 log10(16 pi / R)."""
        return 10.0 * math.log10(16.0 * math.pi / self.room_constant_m2)


def room_acoustics(world: World) -> list[RoomAcoustics]:
    """The rooms of the world's plan that have a ceiling, with their reverberation."""
    plan, materials = world.plan, world.materials
    surfaces = plan.surfaces
    if not surfaces:
        return []
    centre = np.array([s.center for s in surfaces])
    half = np.array([s.half_size for s in surfaces])
    absorb = np.array([materials[s.material].absorption for s in surfaces])
    kinds = np.array([s.kind for s in surfaces])
    slab = np.isin(kinds, ("floor", "roof", "landing"))
    out = []
    for room in plan.rooms:
        cx, cy = (room.xmin + room.xmax) / 2, (room.ymin + room.ymax) / 2
        over = (np.abs(centre[:, 0] - cx) <= half[:, 0]) & (np.abs(centre[:, 1] - cy) <= half[:, 1])
        bottoms = centre[:, 2] - half[:, 2]
        tops = centre[:, 2] + half[:, 2]
        ceiling = np.flatnonzero(
            slab & over & (bottoms > room.z + 1.8) & (bottoms < room.z + plan.floor_height + 0.5)
        )
        below = np.flatnonzero(slab & over & (np.abs(tops - room.z) < 0.05))
        if not len(ceiling) or not len(below):
            continue
        c = ceiling[np.argmin(bottoms[ceiling])]
        height = float(bottoms[c] - room.z)
        w, d = room.xmax - room.xmin, room.ymax - room.ymin
        area, perimeter = w * d, 2 * (w + d)
        near = np.flatnonzero(
            (centre[:, 0] + half[:, 0] > room.xmin - 0.3)
            & (centre[:, 0] - half[:, 0] < room.xmax + 0.3)
            & (centre[:, 1] + half[:, 1] > room.ymin - 0.3)
            & (centre[:, 1] - half[:, 1] < room.ymax + 0.3)
            & (tops > room.z)
            & (bottoms < room.z + height)
        )
        wall_alpha = _wall_absorption(room, height, centre[near], half[near], absorb[near])
        a = area * (absorb[c] + absorb[below[0]]) + perimeter * height * wall_alpha
        total = 2 * area + perimeter * height
        volume = area * height
        mean_alpha = min(a / total, 0.99)
        rt60 = float(np.clip(SABINE_S_PER_M * volume / a, MIN_RT60_S, MAX_RT60_S))
        out.append(
            RoomAcoustics(
                room.name,
                (room.xmin, room.ymin, room.z),
                (room.xmax, room.ymax, room.z + height),
                volume,
                a,
                rt60,
                a / (1.0 - mean_alpha),
            )
        )
    return out


def _wall_absorption(room, height, centre, half, absorb) -> float:
    """Mean absorption round the room's walls, sampled just outside its edges (openings: 1)."""
    pts = []
    for (x0, y0), (x1, y1), (nx, ny) in (
        ((room.xmin, room.ymin), (room.xmax, room.ymin), (0, -1)),
        ((room.xmax, room.ymin), (room.xmax, room.ymax), (1, 0)),
        ((room.xmax, room.ymax), (room.xmin, room.ymax), (0, 1)),
        ((room.xmin, room.ymax), (room.xmin, room.ymin), (-1, 0)),
    ):
        n = max(2, round(math.hypot(x1 - x0, y1 - y0) / PERIMETER_STEP_M))
        for t in (np.arange(n) + 0.5) / n:
            for h in (0.6, 1.6, height - 0.3):
                for off in (0.02, 0.08, 0.16):
                    pts.append(
                        (x0 + t * (x1 - x0) + nx * off, y0 + t * (y1 - y0) + ny * off, room.z + h)
                    )
    p = np.array(pts).reshape(-1, 3, 3)  # (samples, offsets, xyz)
    inside = (np.abs(p[:, :, None, :] - centre[None, None]) <= half[None, None]).all(axis=-1)
    hit = inside.any(axis=2)  # (samples, offsets)
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
    alphas = np.ones(len(p))
    for i in np.flatnonzero(first >= 0):
        boxes = np.flatnonzero(inside[i, first[i]])
        alphas[i] = absorb[boxes].min()
    return float(alphas.mean())


class Reverb:
    """Finds listeners' rooms; gives their decay and the noise their tails are made of.

    The mixer keeps, per listener, the tail's power envelope: each sound adds its tail energy
    times (1 - decay) as an impulse, the envelope decays by ``power_decay`` per sample, and the
    tail is the noise scaled by the envelope's square root. The cost per step is the same for
    one sound or fifty.
    """

    def __init__(self, world: World, rate_hz: int, seed: int = 0):
        self.rate_hz = int(rate_hz)
        self.seed = int(seed)
        self.rooms = room_acoustics(world)
        self._lo = np.array([r.lo for r in self.rooms]).reshape(-1, 3)
        self._hi = np.array([r.hi for r in self.rooms]).reshape(-1, 3)
        self._noise: np.ndarray | None = None
        self._gain_db = [r.diffuse_gain_db for r in self.rooms]
        self._decay = [math.exp(-math.log(1e6) / (r.rt60_s * self.rate_hz)) for r in self.rooms]
        self.predelay_samples = round(PREDELAY_S * self.rate_hz)

    def room_of(self, points: np.ndarray) -> np.ndarray:
        """Index into ``rooms`` of the (first) room holding each point (n, 3), or -1."""
        return containing_box(np.ascontiguousarray(points, dtype=float), self._lo, self._hi)

    def level_db(self, room: int, source, source_db: float, loss_db: float) -> float:
        """Level of the room's diffuse tail for a source of ``source_db`` at 1 m."""
        r = self.rooms[room]
        d2 = 0.0
        for s, lo, hi in zip(source, r.lo, r.hi, strict=True):
            gap = lo - s if s < lo else s - hi if s > hi else 0.0
            d2 += gap * gap
        if d2 == 0.0:  # the source is in the room: its walls are not in the way
            return source_db + self._gain_db[room]
        return source_db - loss_db - 10.0 * math.log10(max(d2, 1.0)) + self._gain_db[room]

    def power_decay(self, room: int) -> float:
        """Factor by which the tail's power falls per sample: 60 dB per RT60."""
        return self._decay[room]

    @property
    def noise(self) -> np.ndarray:
        """float32 (2, NOISE_SAMPLES): two decorrelated unit-variance noises, low-passed."""
        if self._noise is None:
            rng = np.random.default_rng([self.seed, 7])
            n = NOISE_SAMPLES
            f = np.fft.rfftfreq(n, 1.0 / self.rate_hz)
            white = rng.standard_normal((2, n))
            out = np.fft.irfft(np.fft.rfft(white, axis=1) / (1.0 + 1j * f / TAIL_CUTOFF_HZ), n)
            out /= out.std(axis=1, keepdims=True)
            self._noise = out.astype(np.float32)
        return self._noise
