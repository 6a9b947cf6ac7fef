"""The plan of a free-footstep walk: feet, their yaws and their polygons.

Herdt et al. (2010) fix each foot's orientation before the QP from the
reference angular velocity (a foot landing at t_j has yaw ``theta_j =
yaw_rate_ref * t_j``), so the window QP of :mod:`walkqp.mpc.freesteps` stays
linear in the positions.  This module holds what that QP reads about the walk
but does not decide: the placed feet (:class:`Foot`), the rotation R(theta),
the kinematic reachability polygon of a side in the frame of the foot it steps
from, and :class:`FreeStepPlan` (a window's ``geometry``: the timeline's
phases, sides, landing times, yaws, the foot rectangle and the support polygon
of each phase for a set of placed feet).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from typing import NamedTuple

import numpy as np

from walkqp.mpc.gait import Polygon, Timeline, foot_corners, polygon_from_points
from walkqp.mpc.scenario import Scenario


class Foot(NamedTuple):
    """A foot on the ground: its id in the timeline, side, centre (m) and yaw (rad).

    (A named tuple: the replay makes one per placed foot in every timed rebuild.)"""

    id: int
    side: str
    x: float
    y: float
    yaw: float

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y])


def rotation(yaw: float) -> np.ndarray:
    """R(theta), the 2-D rotation by ``yaw`` radians."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def reach_polygon(points: tuple[tuple[float, float], ...], side: str) -> Polygon:
    """The reachability polygon of a ``side`` foot in the frame of the foot it steps from.

    ``points`` are the vertices for a left foot (``mpc.reach``); a right foot's
    polygon is their mirror ``(x, -y)``.
    """
    pts = np.array(points, dtype=float)
    if side == "right":
        pts[:, 1] = -pts[:, 1]
    return polygon_from_points(pts, pts.mean(axis=0))


class FreeStepPlan:
    """Timing, sides, yaws and polygons of a free-footstep walk (a window's ``geometry``).

    The phases, their times and the foot ids come from the scenario's timeline
    (a4); the positions there are ignored except those of the two initial feet.
    ``prev_of[f]`` is the foot that foot f steps from (the stance foot of the
    single support that ends with its landing).
    """

    def __init__(self, sc: Scenario, timeline: Timeline) -> None:
        r = sc.robot
        self.timeline = timeline
        length, width = r.foot_length - 2 * r.margin, r.foot_width - 2 * r.margin
        self.foot = polygon_from_points(foot_corners(0.0, 0.0, length, width), np.zeros(2))
        self.reach = {s: reach_polygon(sc.mpc.reach, s) for s in ("left", "right")}
        self.yaw_rate = float(sc.mpc.yaw_rate_ref)
        self.velocity = np.asarray(sc.mpc.velocity_ref, dtype=float)
        self.side = {f.index: f.side for f in timeline.feet}
        self.t_land = {f.index: f.t_start for f in timeline.feet}
        self.prev_of: dict[int, int] = {}
        ph = timeline.phases
        for p in range(len(ph) - 1):
            if ph[p].kind != "double" and ph[p + 1].kind == "double":
                self.prev_of[max(ph[p + 1].feet)] = ph[p].feet[0]
        #: the yaw each foot lands at when the walk follows the plan (the initial feet: 0)
        self.planned_yaw = {
            f.index: (0.0 if f.t_start <= 0.0 else self.yaw(f.index)) for f in timeline.feet
        }
        #: prev_of as an array by foot id (-1: no foot before), for compiled readers
        self.prev_array = np.full(max(self.side) + 1, -1, dtype=np.int64)
        for f, p in self.prev_of.items():
            self.prev_array[f] = p

    def yaw(self, foot: int) -> float:
        """theta_f = yaw_rate_ref * (landing time of f): fixed before any QP."""
        return self.yaw_rate * self.t_land[foot]

    def initial_feet(self) -> dict[int, Foot]:
        """The two feet the walk starts on (placed from the start)."""
        return {
            f.index: Foot(f.index, f.side, f.x, f.y, 0.0)
            for f in self.timeline.feet
            if f.t_start <= 0.0
        }

    def foot_polygon(self, f: Foot) -> Polygon:
        """The rectangle of a placed foot, rotated by its yaw, in world coordinates.

        Edge j is edge j of the local rectangle (normal ``R n_j``), whatever the yaw.
        """
        R = rotation(f.yaw)
        normals = self.foot.normals @ R.T
        return Polygon(
            normals,
            self.foot.offsets + normals @ f.position,
            self.foot.vertices @ R.T + f.position,
            f.position,
        )

    def hull(self, a: Foot, b: Foot) -> Polygon:
        """Convex hull of two placed feet (a double support with both on the ground)."""
        pa, pb = self.foot_polygon(a), self.foot_polygon(b)
        return polygon_from_points(
            np.vstack([pa.vertices, pb.vertices]), (a.position + b.position) / 2
        )

    def support(self, phase: int, placed: Collection[int]) -> tuple[int, int, int]:
        """(polygon foot, reference foot, other foot) of a sample in ``phase``.

        A single support: (f, f, -1).  A double support with both feet placed:
        (-1, landed foot, other) (its hull; the initial one's reference is the
        middle, returned as reference -1); otherwise (landed, landed, -1).
        ``placed``: the ids of the feet on the ground.
        """
        ph = self.timeline.phases[phase]
        if ph.kind != "double":
            return ph.feet[0], ph.feet[0], -1
        a, b = min(ph.feet), max(ph.feet)
        if a in placed and b in placed:
            return -1, (-1 if phase == 0 else b), a
        return b, b, -1

    def support_polygon(self, t: float, placed: Mapping[int, Foot]) -> Polygon | None:
        """The polygon of the support at instant t, or None when a free foot is not placed."""
        ph = self.timeline.phase_at(t)
        poly, _ref, other = self.support(ph.index, placed)
        if poly == -1:
            return self.hull(placed[other], placed[max(ph.feet)])
        return self.foot_polygon(placed[poly]) if poly in placed else None
