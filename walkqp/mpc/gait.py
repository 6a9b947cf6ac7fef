"""Gait timeline and support polygons (assumptions a1-a4, eq. 5).

The footstep plan is fixed in advance (a1) on flat ground (a2) with
predetermined single- and double-support durations (a4).  The timeline is a
list of :class:`Phase` objects covering [0, inf); each carries the support
polygon written as ``a_r . z <= b_r`` with unit outward normals ``a_r`` (so a
row's residual is a distance in metres).  In the paper's notation (5),
``E_k = -[a_r]`` and ``e_k = [b_r]``.

A sample at time t belongs to the phase with ``t_start < t <= t_end``: the ZMP
sample z_k closes the interval (t_{k-1}, t_k], which never straddles a
support change when the sampling respects criterion c2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from walkqp.mpc.scenario import Footstep, Scenario

_EPS = 1e-9


@dataclass(frozen=True)
class Polygon:
    """Convex support polygon ``normals @ z <= offsets``.

    Edges are ordered by the angle of their outward normal in [0, 2 pi),
    starting with the front edge (normal +x), so that edge j of the same foot
    is the same constraint c^j in every sample (regular constraints).
    """

    normals: np.ndarray  # (p, 2), unit rows
    offsets: np.ndarray  # (p,)
    vertices: np.ndarray  # (p, 2), counterclockwise
    centre: np.ndarray  # (2,), the reference S_ref for this support

    @property
    def n_edges(self) -> int:
        return int(self.offsets.shape[0])

    def E_e(self) -> tuple[np.ndarray, np.ndarray]:
        """The paper's form (5): ``E z + e >= 0``."""
        return -self.normals, self.offsets.copy()

    def distance_outside(self, z: np.ndarray) -> np.ndarray:
        """Largest edge violation (m) of each point of ``z`` (..., 2); <= 0 inside."""
        return np.max(np.asarray(z) @ self.normals.T - self.offsets, axis=-1)

    def midpoint(self) -> np.ndarray:
        """A point strictly inside: the mean of the vertices."""
        return self.vertices.mean(axis=0)


def foot_corners(x: float, y: float, length: float, width: float) -> np.ndarray:
    """The four corners of an axis-aligned foot rectangle centred at (x, y)."""
    hl, hw = length / 2.0, width / 2.0
    return np.array([[x + hl, y + hw], [x - hl, y + hw], [x - hl, y - hw], [x + hl, y - hw]])


def polygon_from_points(points: np.ndarray, centre: np.ndarray) -> Polygon:
    """Convex hull of ``points`` as a :class:`Polygon`, collinear vertices removed.

    Staggered feet give a hexagon (6 edges), side-by-side feet a rectangle (4).
    """
    hull = ConvexHull(points)
    verts = points[hull.vertices]  # counterclockwise in 2-D
    keep = []
    n = len(verts)
    for i in range(n):
        a, b, c = verts[i - 1], verts[i], verts[(i + 1) % n]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if abs(cross) > 1e-12:
            keep.append(b)
    verts = np.array(keep)
    edges = np.roll(verts, -1, axis=0) - verts
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = np.einsum("ij,ij->i", normals, verts)
    angle = np.mod(np.arctan2(normals[:, 1], normals[:, 0]) + 1e-9, 2 * math.pi)
    order = np.argsort(angle, kind="stable")
    # vertices re-ordered so that vertex j starts edge j
    return Polygon(normals[order], offsets[order], verts[order], np.asarray(centre, float))


@dataclass(frozen=True)
class PlacedFoot:
    """A footstep with its index and the time span it is on the ground."""

    index: int
    side: str
    x: float
    y: float
    t_start: float
    t_end: float


@dataclass(frozen=True)
class Phase:
    """One support phase: kind ``left``/``right`` (single support on that foot) or ``double``."""

    index: int
    kind: str
    t_start: float
    t_end: float
    feet: tuple[int, ...]
    polygon: Polygon


@dataclass(frozen=True)
class Timeline:
    """The gait: footsteps and phases covering [0, inf)."""

    feet: tuple[PlacedFoot, ...]
    phases: tuple[Phase, ...]
    ends: np.ndarray  # (n_phases,) t_end of each phase, the last one inf

    def phase_index(self, t: np.ndarray | float) -> np.ndarray:
        """Phase of each sample time: the phase with ``t_start < t <= t_end``."""
        return np.searchsorted(self.ends, np.asarray(t) - _EPS, side="left")

    def phase_at(self, t: float) -> Phase:
        """The phase holding instant ``t`` (half-open ``[t_start, t_end)``)."""
        return self.phases[int(np.searchsorted(self.ends, t + _EPS, side="right"))]

    def change_times(self, t0: float, t1: float) -> list[float]:
        """Support change times strictly inside (t0, t1)."""
        return [float(e) for e in self.ends[:-1] if t0 + _EPS < e < t1 - _EPS]


def _landings(sc: Scenario) -> list[Footstep]:
    g = sc.gait
    if g.footsteps:
        return list(g.footsteps)
    swing = "left" if g.first_support == "right" else "right"
    out = []
    for i in range(1, g.n_steps + 1):
        x = (i if i < g.n_steps else i - 1) * g.step_length
        y = g.step_width / 2 if swing == "left" else -g.step_width / 2
        out.append(Footstep(swing, x, y))
        swing = "left" if swing == "right" else "right"
    return out


def build_timeline(sc: Scenario) -> Timeline:
    """Footsteps and support phases of a scenario.

    Phase 0 is the initial double support; then, for each landing, a single
    support on the stance foot followed by a double support with the landed
    foot (the last landing starts the final, unbounded double support).
    """
    r, g = sc.robot, sc.gait
    length, width = r.foot_length - 2 * r.margin, r.foot_width - 2 * r.margin
    on_ground: dict[str, list] = {
        "left": [0 if g.first_support == "left" else 1, "left", 0.0, g.step_width / 2, 0.0],
        "right": [0 if g.first_support == "right" else 1, "right", 0.0, -g.step_width / 2, 0.0],
    }
    placed: list[PlacedFoot] = []
    phases: list[Phase] = []

    def single(side: str) -> Polygon:
        f = on_ground[side]
        return polygon_from_points(foot_corners(f[2], f[3], length, width), np.array([f[2], f[3]]))

    def double() -> Polygon:
        lf, rf = on_ground["left"], on_ground["right"]
        pts = np.vstack(
            [foot_corners(lf[2], lf[3], length, width), foot_corners(rf[2], rf[3], length, width)]
        )
        return polygon_from_points(pts, np.array([(lf[2] + rf[2]) / 2, (lf[3] + rf[3]) / 2]))

    def feet_ids() -> tuple[int, ...]:
        return tuple(sorted((on_ground["left"][0], on_ground["right"][0])))

    landings = _landings(sc)
    t = g.initial_double_support if landings else math.inf
    phases.append(Phase(0, "double", 0.0, t, feet_ids(), double()))
    next_index = 2
    for k, step_ in enumerate(landings):
        stance = "left" if step_.side == "right" else "right"
        phases.append(
            Phase(
                len(phases),
                stance,
                t,
                t + g.single_support,
                (on_ground[stance][0],),
                single(stance),
            )
        )
        lifted = on_ground[step_.side]
        placed.append(PlacedFoot(lifted[0], lifted[1], lifted[2], lifted[3], lifted[4], t))
        t += g.single_support
        on_ground[step_.side] = [next_index, step_.side, step_.x, step_.y, t]
        next_index += 1
        last = k == len(landings) - 1
        t_end = math.inf if last else t + g.double_support
        phases.append(Phase(len(phases), "double", t, t_end, feet_ids(), double()))
        t = t_end
    for f in sorted(on_ground.values(), key=lambda f: f[0]):
        placed.append(PlacedFoot(f[0], f[1], f[2], f[3], f[4], math.inf))
    placed.sort(key=lambda f: f.index)
    ends = np.array([p.t_end for p in phases])
    return Timeline(tuple(placed), tuple(phases), ends)


@dataclass(frozen=True)
class GeometryTable:
    """Per-phase polygon geometry, flat, to place Z^f points quickly.

    ``normals[start[p] + j]`` and ``vertices[start[p] + j]`` are edge j of
    phase p (vertex j starts edge j); ``centroid[p]`` is inside the polygon.
    """

    start: np.ndarray
    count: np.ndarray
    normals: np.ndarray
    vertices: np.ndarray
    centroid: np.ndarray
    centre: np.ndarray
    ends: np.ndarray


def geometry_table(timeline: Timeline) -> GeometryTable:
    """Flat polygon table of a :class:`walkqp.mpc.gait.Timeline`."""
    polys = [p.polygon for p in timeline.phases]
    count = np.array([p.n_edges for p in polys], dtype=int)
    start = np.concatenate(([0], np.cumsum(count)[:-1])).astype(int)
    return GeometryTable(
        start=start,
        count=count,
        normals=np.vstack([p.normals for p in polys]),
        vertices=np.vstack([p.vertices for p in polys]),
        centroid=np.array([p.midpoint() for p in polys]),
        centre=np.array([p.centre for p in polys]),
        ends=np.asarray(timeline.ends, dtype=float),
    )
