"""Footstep plans generated from a path: straight lines and constant-curvature arcs.

The walk follows a path of *strides*: pose 0 is the standing pose at the
origin (heading 0), and each stride moves the pose along the path by its step
length ``L`` while the heading turns by ``d theta``.  A segment of ``n``
strides with total turn ``theta`` has ``d theta = theta / n``; on a
constant-curvature arc of radius ``R = L / d theta`` stride j of a segment
starting at pose ``(p_0, theta_0)`` ends at::

    theta_j = theta_0 + j d theta
    p_j     = p_0 + R [sin theta_j - sin theta_0,  cos theta_0 - cos theta_j]

(the arc length of each stride is L; ``d theta = 0`` gives the straight line
``p_j = p_0 + j L [cos theta_0, sin theta_0]``).  A foot placed at pose
``(p, theta)`` with step width w has its centre at ``p +- (w / 2) n(theta)``,
``n(theta) = [-sin theta, cos theta]`` the left normal of the path (+ for the
left foot), and its yaw is the heading theta.

Landing i (1-based) puts the swing foot at pose i; after the last stride a
closing step brings the other foot beside it (pose M again), so the walk
starts and stops in double support with the feet side by side.  A single
straight segment of ``n_steps - 1`` strides reproduces the plan of
:class:`walkqp.mpc.scenario.Gait` (step i at x = i L, the last at
(n_steps - 1) L) bit for bit.

The module is plain geometry (no scenario import), so the scenario parser can
check a generated plan (e.g. that consecutive feet do not overlap) before any
timeline exists.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Landing",
    "Stride",
    "path_landings",
    "path_poses",
    "rectangle_corners",
    "rectangles_overlap",
]


@dataclass(frozen=True)
class Stride:
    """A run of ``n_steps`` strides of equal length, width and turn (radians in total)."""

    n_steps: int
    step_length: float
    step_width: float
    turn: float = 0.0


@dataclass(frozen=True)
class Landing:
    """A generated foot placement: side, centre (x, y) and yaw (radians)."""

    side: str
    x: float
    y: float
    yaw: float


def path_poses(strides: Sequence[Stride], width0: float) -> list[tuple[float, float, float, float]]:
    """The poses ``(x, y, heading, width)`` of the path, pose 0 at the origin first.

    Pose 0 (the standing pose) has heading 0 and width ``width0``; each pose
    of a run gets that run's width.  See the module docstring for the arc
    formula.
    """
    x, y, th = 0.0, 0.0, 0.0
    poses = [(x, y, th, width0)]
    for run in strides:
        x0, y0, th0 = x, y, th
        dth = run.turn / run.n_steps
        c0, s0 = math.cos(th0), math.sin(th0)
        for j in range(1, run.n_steps + 1):
            if dth == 0.0:
                x, y = x0 + j * run.step_length * c0, y0 + j * run.step_length * s0
                th = th0
            else:
                th = th0 + j * dth
                radius = run.step_length / dth
                x = x0 + radius * (math.sin(th) - s0)
                y = y0 + radius * (c0 - math.cos(th))
            poses.append((x, y, th, run.step_width))
    return poses


def _foot(side: str, pose: tuple[float, float, float, float]) -> Landing:
    x, y, th, w = pose
    sign = 1.0 if side == "left" else -1.0
    half = sign * w / 2
    return Landing(side, x + half * -math.sin(th), y + half * math.cos(th), th)


def path_landings(strides: Sequence[Stride], first_support: str, width0: float) -> list[Landing]:
    """The landings of a walk along the path of ``strides`` (see the module docstring).

    The first swing foot is the one not in ``first_support``; landing i puts
    the swing foot at pose i, and a closing landing puts the other foot at the
    last pose: M strides give M + 1 landings (no strides: one step in place).
    ``width0`` is the width of the standing pose.
    """
    poses = path_poses(strides, width0)
    swing = "left" if first_support == "right" else "right"
    out = []
    for pose in poses[1:]:
        out.append(_foot(swing, pose))
        swing = "left" if swing == "right" else "right"
    out.append(_foot(swing, poses[-1]))
    return out


def rectangle_corners(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) of a ``length x width`` rectangle centred at (x, y), turned by ``yaw``.

    Counterclockwise from the front-left corner: in the foot frame
    ``(+l/2, +w/2), (-l/2, +w/2), (-l/2, -w/2), (+l/2, -w/2)``, then rotated by
    ``R(yaw)`` and moved to (x, y).  ``yaw = 0`` gives exactly the axis-aligned
    corners ``x +- l/2, y +- w/2``.
    """
    hl, hw = length / 2.0, width / 2.0
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    if yaw == 0.0:
        return local + np.array([x, y])
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([x, y])


def rectangles_overlap(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether two convex quadrilaterals (4, 2) overlap by more than ``tol`` (separating axes).

    Touching along an edge (feet side by side at exactly the foot width) is
    not an overlap.
    """
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for e in edges:
            n = np.array([e[1], -e[0]]) / math.hypot(e[0], e[1])
            pa, pb = a @ n, b @ n
            if pa.max() <= pb.min() + tol or pb.max() <= pa.min() + tol:
                return False
    return True
