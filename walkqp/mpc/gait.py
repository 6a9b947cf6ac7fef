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

Feet may be turned (a yaw per footstep, e.g. along a curved path from
:mod:`walkqp.mpc.plan`): a single-support polygon is the rotated foot
rectangle, a double-support polygon the convex hull of both rotated feet, so
the normals stay unit and (5) keeps its form.  Edge order (the j of c_k^j in
the sliding guess, III-C o1): counterclockwise, starting with the edge whose
outward normal is closest to the polygon's heading -- the foot's yaw (its
front edge) in single support, the mean yaw of the two feet in double
support.  The order depends on the polygon only, so it is the same in every
window that sees the polygon; with all yaws 0 it is the order by the normal's
angle from +x (front edge first) that straight walks always had.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from walkqp.mpc.plan import rectangle_corners
from walkqp.mpc.scenario import Scenario

_EPS = 1e-9


@dataclass(frozen=True)
class Polygon:
    """Convex support polygon ``normals @ z <= offsets``.

    Edges are counterclockwise, starting with the front edge (the outward
    normal closest to ``heading``; normal +x for a foot aligned with x), so
    that edge j of the same foot is the same constraint c^j in every sample
    (regular constraints).
    """

    normals: np.ndarray  # (p, 2), unit rows
    offsets: np.ndarray  # (p,)
    vertices: np.ndarray  # (p, 2), counterclockwise
    centre: np.ndarray  # (2,), the reference S_ref for this support
    heading: float = 0.0  # radians: the foot's yaw, or the mean yaw of both feet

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


def foot_corners(x: float, y: float, length: float, width: float, yaw: float = 0.0) -> np.ndarray:
    """The four corners of a foot rectangle centred at (x, y), turned by ``yaw`` (radians).

    Counterclockwise from the front-left corner; ``yaw = 0`` is axis-aligned
    (:func:`walkqp.mpc.plan.rectangle_corners`).
    """
    return rectangle_corners(x, y, yaw, length, width)


def mean_heading(a: float, b: float) -> float:
    """The mean direction of two yaws, ``atan2(sin a + sin b, cos a + cos b)`` (radians)."""
    if a == b:
        return a
    return math.atan2(math.sin(a) + math.sin(b), math.cos(a) + math.cos(b))


def polygon_from_points(points: np.ndarray, centre: np.ndarray, heading: float = 0.0) -> Polygon:
    """Convex hull of ``points`` as a :class:`Polygon`, collinear vertices removed.

    Staggered feet give a hexagon (6 edges), side-by-side feet a rectangle
    (4); turned feet may give up to 8.  The edges run counterclockwise from
    the one whose outward normal is closest to ``heading`` (a tie within 1e-9
    rad goes to the counterclockwise side).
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
    # angle of each normal from the heading, in [-pi, pi)
    rel = np.mod(np.arctan2(normals[:, 1], normals[:, 0]) - heading + math.pi, 2 * math.pi)
    rel -= math.pi
    p = len(verts)
    first = min(range(p), key=lambda j: (round(abs(float(rel[j])), 9), bool(rel[j] < 0)))
    order = (np.arange(p) + first) % p  # the hull is counterclockwise already
    # vertices re-ordered so that vertex j starts edge j
    return Polygon(
        normals[order], offsets[order], verts[order], np.asarray(centre, float), float(heading)
    )


@dataclass(frozen=True)
class PlacedFoot:
    """A footstep with its index, yaw (radians) and the time span it is on the ground."""

    index: int
    side: str
    x: float
    y: float
    t_start: float
    t_end: float
    yaw: float = 0.0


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


def build_timeline(sc: Scenario) -> Timeline:
    """Footsteps and support phases of a scenario.

    Phase 0 is the initial double support; then, for each landing, a single
    support on the stance foot followed by a double support with the landed
    foot (the last landing starts the final, unbounded double support).
    """
    r, g = sc.robot, sc.gait
    length, width = r.foot_length - 2 * r.margin, r.foot_width - 2 * r.margin
    # [index, side, x, y, t_start, yaw] of the foot on the ground on each side
    on_ground: dict[str, list] = {
        "left": [0 if g.first_support == "left" else 1, "left", 0.0, g.step_width / 2, 0.0, 0.0],
        "right": [
            0 if g.first_support == "right" else 1,
            "right",
            0.0,
            -g.step_width / 2,
            0.0,
            0.0,
        ],
    }
    placed: list[PlacedFoot] = []
    phases: list[Phase] = []

    def single(side: str) -> Polygon:
        f = on_ground[side]
        corners = foot_corners(f[2], f[3], length, width, f[5])
        return polygon_from_points(corners, np.array([f[2], f[3]]), f[5])

    def double() -> Polygon:
        lf, rf = on_ground["left"], on_ground["right"]
        pts = np.vstack(
            [
                foot_corners(lf[2], lf[3], length, width, lf[5]),
                foot_corners(rf[2], rf[3], length, width, rf[5]),
            ]
        )
        centre = np.array([(lf[2] + rf[2]) / 2, (lf[3] + rf[3]) / 2])
        return polygon_from_points(pts, centre, mean_heading(lf[5], rf[5]))

    def feet_ids() -> tuple[int, ...]:
        return tuple(sorted((on_ground["left"][0], on_ground["right"][0])))

    landings = g.landings()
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
        placed.append(
            PlacedFoot(lifted[0], lifted[1], lifted[2], lifted[3], lifted[4], t, lifted[5])
        )
        t += g.single_support
        on_ground[step_.side] = [next_index, step_.side, step_.x, step_.y, t, step_.yaw]
        next_index += 1
        last = k == len(landings) - 1
        t_end = math.inf if last else t + g.double_support
        phases.append(Phase(len(phases), "double", t, t_end, feet_ids(), double()))
        t = t_end
    for f in sorted(on_ground.values(), key=lambda f: f[0]):
        placed.append(PlacedFoot(f[0], f[1], f[2], f[3], f[4], math.inf, f[5]))
    placed.sort(key=lambda f: f.index)
    ends = np.array([p.t_end for p in phases])
    return Timeline(tuple(placed), tuple(phases), ends)


@dataclass(frozen=True)
class GeometryTable:
    """Per-phase polygon geometry, flat, to place Z^f points quickly.

    ``normals[start[p] + j]`` and ``vertices[start[p] + j]`` are edge j of
    phase p (vertex j starts edge j); ``centroid[p]`` is inside the polygon;
    ``heading[p]`` is the polygon's heading (radians: the foot's yaw, the
    mean yaw in double support), the frame in which the hot start tells the
    lateral side of a step from its forward part.
    """

    start: np.ndarray
    count: np.ndarray
    normals: np.ndarray
    vertices: np.ndarray
    centroid: np.ndarray
    centre: np.ndarray
    ends: np.ndarray
    heading: np.ndarray | None = None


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
        heading=np.array([p.heading for p in polys], dtype=float),
    )
