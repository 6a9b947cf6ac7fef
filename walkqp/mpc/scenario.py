"""Walking scenarios: TOML files validated into frozen data classes.

A scenario holds everything one rollout needs: the robot (3D-LIP height, foot
size), the predefined footstep plan and its timing (assumptions a1-a4 of
Dimitrov et al. 2008), the MPC gains alpha and beta of eq. (11), the sampling
scheme (Section III-A and III-E), the length of the run and the pushes.

Every key is checked: an unknown key, a wrong type, a negative or inconsistent
duration, a preview that is not a multiple of the sampling, or feet that
overlap raise :class:`ScenarioError`, whose message names the file and key.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from walkqp.mpc.plan import Stride, path_landings, rectangle_corners, rectangles_overlap

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"
_TOL = 1e-9


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the file and the key."""

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source, self.key = source, key
        super().__init__(f"{source}: {key}: {message}")


@dataclass(frozen=True)
class Robot:
    """HRP-2-like parameters. ``margin`` shrinks each foot rectangle on every side."""

    com_height: float = 0.814
    gravity: float = 9.81
    foot_length: float = 0.2172
    foot_width: float = 0.138
    margin: float = 0.0


@dataclass(frozen=True)
class Footstep:
    """One planned foot placement: a rectangle centred at (x, y), turned by ``yaw``.

    ``yaw`` is in radians (counterclockwise from +x; 0 = axis-aligned).  In a
    TOML file the key ``yaw`` of ``[[gait.footsteps]]`` is in degrees.
    """

    side: str
    x: float
    y: float
    yaw: float = 0.0


@dataclass(frozen=True)
class Segment:
    """A run of ``n_steps`` strides along the path (``[[gait.segment]]``).

    ``turn`` is the heading change over the run, in degrees (0: straight;
    > 0: to the left, a constant-curvature arc), see :mod:`walkqp.mpc.plan`.
    """

    n_steps: int
    step_length: float
    step_width: float
    turn: float = 0.0


@dataclass(frozen=True)
class Gait:
    """Footstep plan and support timing (assumptions a1-a4).

    The robot starts in double support on two feet at x = 0, y = +-step_width/2
    for ``initial_double_support`` seconds, then alternates single support
    (``single_support``) and double support (``double_support``).  Step i
    (1-based) lands the swing foot at x = i * step_length; the last step brings
    the feet side by side, and the final double support lasts forever.  An
    explicit ``footsteps`` list replaces the generated landing positions.

    Plans from a path (:mod:`walkqp.mpc.plan`): ``path = "arc"`` turns the
    heading by ``turn`` degrees, evenly over the ``n_steps - 1`` strides (a
    constant-curvature arc of arc length ``step_length`` per stride); a list
    of ``segments`` chains runs of their own length, width and turn (then
    ``n_steps`` is their stride count + 1, the closing step).  Each foot sits
    at +-width/2 normal to the path with yaw = the path heading.
    """

    first_support: str = "right"
    step_length: float = 0.2
    step_width: float = 0.19
    n_steps: int = 14
    single_support: float = 0.7
    double_support: float = 0.1
    initial_double_support: float = 0.8
    footsteps: tuple[Footstep, ...] = ()
    path: str = "straight"
    turn: float = 0.0
    segments: tuple[Segment, ...] = ()

    def strides(self) -> list[Stride]:
        """The path's runs of strides, turns in radians (see :mod:`walkqp.mpc.plan`)."""
        if self.segments:
            return [
                Stride(s.n_steps, s.step_length, s.step_width, math.radians(s.turn))
                for s in self.segments
            ]
        if self.n_steps < 2:
            return []
        turn = math.radians(self.turn) if self.path == "arc" else 0.0
        return [Stride(self.n_steps - 1, self.step_length, self.step_width, turn)]

    def landings(self) -> list[Footstep]:
        """Every landing of the plan: the explicit ``footsteps``, or those of the path."""
        if self.footsteps:
            return list(self.footsteps)
        if self.n_steps == 0:
            return []
        return [
            Footstep(f.side, f.x, f.y, f.yaw)
            for f in path_landings(self.strides(), self.first_support, self.step_width)
        ]


#: jrl-walkgen's kinematic reachability polygon (RelativeFeetInequalities): where a
#: left foot may land in the frame of the right foot it steps from (x forward, y left);
#: a right foot's polygon is its mirror.  Its lowest edge, y = 0.2 m, is the minimum
#: lateral distance between the feet centres.
DEFAULT_REACH: tuple[tuple[float, float], ...] = (
    (-0.28, 0.2),
    (-0.2, 0.3),
    (0.0, 0.4),
    (0.2, 0.3),
    (0.28, 0.2),
)


@dataclass(frozen=True)
class MPC:
    """Gains of eq. (11), the preview length T^p (seconds) and the footstep mode.

    ``footsteps = "fixed"`` (default) walks the predefined plan of [gait] with
    objective (11).  ``"free"`` places the next footsteps automatically (Herdt
    et al. 2010, :mod:`walkqp.mpc.freesteps`): the landing positions in the
    preview are variables, the objective tracks ``velocity_ref`` (m/s, in the
    frame of the reference heading ``yaw_rate_ref * t``) with weight ``alpha``
    and pulls the ZMP to the centre of its foot with weight ``beta`` (the jerk
    weight is 1), each foot's yaw is ``yaw_rate_ref`` (rad/s) times its landing
    time, and every landing lies in ``reach`` (vertices of a convex polygon, a
    left foot in the frame of the right foot it steps from; mirrored for a right
    foot).  The support timing stays the one of [gait].
    """

    alpha: float = 10.0
    beta: float = 2.0
    preview: float = 1.5
    footsteps: str = "fixed"
    velocity_ref: tuple[float, float] = (0.0, 0.0)
    yaw_rate_ref: float = 0.0
    reach: tuple[tuple[float, float], ...] = DEFAULT_REACH


@dataclass(frozen=True)
class Sampling:
    """Sampling scheme of the preview.

    - ``constant``: T_k = ``period`` for all k (Section III-A);
    - ``variable``: ``n_intervals`` intervals drawn from ``intervals`` summing to
      the preview, never skipping a support change (III-E.2);
    - ``fast``: ``period`` sampling with the first interval split into
      ``period / control_period`` sub-intervals, control every
      ``control_period`` (III-E.1).
    """

    scheme: str = "constant"
    period: float = 0.02
    intervals: tuple[float, ...] = (0.02, 0.04, 0.06)
    n_intervals: int = 32
    control_period: float = 0.005

    @property
    def control_dt(self) -> float:
        """Time between two windows (the applied control period)."""
        if self.scheme == "fast":
            return self.control_period
        if self.scheme == "variable":
            return min(self.intervals)
        return self.period


@dataclass(frozen=True)
class Push:
    """Instantaneous jump of the CoM velocity/acceleration before a window."""

    window: int
    velocity: tuple[float, float] = (0.0, 0.0)
    acceleration: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class Run:
    """Length of the rollout.

    ``settle`` seconds are simulated before the first recorded window so the
    walk has entered its periodic gait; ``windows`` windows are recorded.  A
    fall is declared when the CoM ground projection is farther than
    ``fall_distance`` metres from the current support polygon.
    """

    settle: float = 1.6
    windows: int = 300
    fall_distance: float = 0.15


@dataclass(frozen=True)
class Baseline:
    """Kajita et al. (2003) ZMP preview control run on the same plan and pushes.

    Standard parameters: control period ``dt`` 5 ms, ``preview`` 1.6 s,
    ``Qe`` = 1, ``R`` = 1e-6 (Qx = 0).
    """

    preview_control: bool = False
    dt: float = 0.005
    preview: float = 1.6
    Qe: float = 1.0
    R: float = 1e-6


@dataclass(frozen=True)
class Scenario:
    """A fully resolved scenario."""

    name: str
    description: str = ""
    robot: Robot = field(default_factory=Robot)
    gait: Gait = field(default_factory=Gait)
    mpc: MPC = field(default_factory=MPC)
    sampling: Sampling = field(default_factory=Sampling)
    run: Run = field(default_factory=Run)
    pushes: tuple[Push, ...] = ()
    baseline: Baseline = field(default_factory=Baseline)
    source: str = ""

    @property
    def settle_windows(self) -> int:
        """Windows simulated before the first recorded one."""
        return int(round(self.run.settle / self.sampling.control_dt))

    def replace_run(self, **changes: Any) -> Scenario:
        """A copy with some :class:`Run` fields changed (e.g. fewer windows)."""
        from dataclasses import replace

        return replace(self, run=replace(self.run, **changes))


# --------------------------------------------------------------------- schema

Check = Callable[[Any], str | None]


def _num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _positive(v: Any) -> str | None:
    return None if _num(v) and v > 0 else "must be a positive number"


def _nonneg(v: Any) -> str | None:
    return None if _num(v) and v >= 0 else "must be a non-negative number"


def _posint(v: Any) -> str | None:
    return (
        None
        if isinstance(v, int) and not isinstance(v, bool) and v > 0
        else "must be a positive integer"
    )


def _nonnegint(v: Any) -> str | None:
    return (
        None
        if isinstance(v, int) and not isinstance(v, bool) and v >= 0
        else "must be a non-negative integer"
    )


def _choice(*names: str) -> Check:
    def check(v: Any) -> str | None:
        return None if v in names else f"must be one of {', '.join(map(repr, names))}"

    return check


def _pair(v: Any) -> str | None:
    ok = isinstance(v, list) and len(v) == 2 and all(_num(a) for a in v)
    return None if ok else "must be a list of two numbers [x, y]"


def _intervals(v: Any) -> str | None:
    ok = isinstance(v, list) and len(v) > 0 and all(_num(a) and a > 0 for a in v)
    return None if ok else "must be a non-empty list of positive numbers (seconds)"


def _points(v: Any) -> str | None:
    ok = isinstance(v, list) and len(v) >= 3 and all(_pair(p) is None for p in v)
    return None if ok else "must be a list of at least three points [x, y] (m)"


def _string(v: Any) -> str | None:
    return None if isinstance(v, str) else "must be a string"


_SCHEMA: dict[str, dict[str, Check]] = {
    "robot": {
        "com_height": _positive,
        "gravity": _positive,
        "foot_length": _positive,
        "foot_width": _positive,
        "margin": _nonneg,
    },
    "gait": {
        "first_support": _choice("left", "right"),
        "step_length": lambda v: None if _num(v) else "must be a number",
        "step_width": _positive,
        "n_steps": _nonnegint,
        "single_support": _positive,
        "double_support": _positive,
        "initial_double_support": _positive,
        "footsteps": lambda v: None if isinstance(v, list) else "must be an array of tables",
        "path": _choice("straight", "arc"),
        "turn": lambda v: None if _num(v) else "must be a number (degrees)",
        "segment": lambda v: None if isinstance(v, list) else "must be an array of tables",
    },
    "mpc": {
        "alpha": _nonneg,
        "beta": _nonneg,
        "preview": _positive,
        "footsteps": _choice("fixed", "free"),
        "velocity_ref": _pair,
        "yaw_rate_ref": lambda v: None if _num(v) else "must be a number (rad/s)",
        "reach": _points,
    },
    "sampling": {
        "scheme": _choice("constant", "variable", "fast"),
        "period": _positive,
        "intervals": _intervals,
        "n_intervals": _posint,
        "control_period": _positive,
    },
    "run": {"settle": _nonneg, "windows": _posint, "fall_distance": _positive},
    "baseline": {
        "preview_control": lambda v: None if isinstance(v, bool) else "must be true or false",
        "dt": _positive,
        "preview": _positive,
        "Qe": _positive,
        "R": _positive,
    },
}
_PUSH_SCHEMA: dict[str, Check] = {"window": _nonnegint, "velocity": _pair, "acceleration": _pair}
_FOOTSTEP_SCHEMA: dict[str, Check] = {
    "side": _choice("left", "right"),
    "x": lambda v: None if _num(v) else "must be a number",
    "y": lambda v: None if _num(v) else "must be a number",
    "yaw": lambda v: None if _num(v) else "must be a number (degrees)",
}
_SEGMENT_SCHEMA: dict[str, Check] = {
    "n_steps": _posint,
    "step_length": lambda v: None if _num(v) else "must be a number",
    "step_width": _positive,
    "turn": lambda v: None if _num(v) else "must be a number (degrees)",
}
_TOP = {"name": _string, "description": _string}


def _check_table(
    source: str, prefix: str, table: Mapping[str, Any], schema: Mapping[str, Check]
) -> None:
    for key, value in table.items():
        if key not in schema:
            raise ScenarioError(
                source, f"{prefix}{key}", f"unknown key (valid: {', '.join(schema)})"
            )
        problem = schema[key](value)
        if problem:
            raise ScenarioError(source, f"{prefix}{key}", f"{problem}, got {value!r}")


def _segments(source: str, gait_d: dict[str, Any]) -> tuple[Segment, ...]:
    """The ``[[gait.segment]]`` runs (popped from ``gait_d``), checked against the other keys.

    A segment list replaces ``path``/``turn`` (each run has its own turn) and
    fixes ``n_steps`` (strides + 1); none of these plans mixes with explicit
    ``footsteps``.  Missing ``step_length``/``step_width`` come from ``[gait]``.
    """
    raw = gait_d.pop("segment", [])
    path, turn = gait_d.get("path", "straight"), gait_d.get("turn", 0.0)
    if path == "straight" and turn != 0:
        raise ScenarioError(
            source, "gait.turn", f"a straight path cannot turn (got {turn!r}): set path = 'arc'"
        )
    defaults = Gait()
    length = float(gait_d.get("step_length", defaults.step_length))
    width = float(gait_d.get("step_width", defaults.step_width))
    out: list[Segment] = []
    for i, seg in enumerate(raw):
        key = f"gait.segment[{i}]"
        if not isinstance(seg, dict):
            raise ScenarioError(
                source, key, "must be a table {n_steps, step_length, step_width, turn}"
            )
        _check_table(source, f"{key}.", seg, _SEGMENT_SCHEMA)
        if "n_steps" not in seg:
            raise ScenarioError(source, f"{key}.n_steps", "missing")
        out.append(
            Segment(
                n_steps=seg["n_steps"],
                step_length=float(seg.get("step_length", length)),
                step_width=float(seg.get("step_width", width)),
                turn=float(seg.get("turn", 0.0)),
            )
        )
    if out:
        if path == "arc":
            raise ScenarioError(
                source, "gait.path", "'arc' with [[gait.segment]]: the segments carry the turns"
            )
        n = sum(seg.n_steps for seg in out) + 1
        if "n_steps" in gait_d and gait_d["n_steps"] != n:
            raise ScenarioError(
                source,
                "gait.n_steps",
                f"{gait_d['n_steps']} disagrees with the segments ({n - 1} strides + the closing step = {n})",
            )
        gait_d["n_steps"] = n
    elif path == "arc" and gait_d.get("n_steps", defaults.n_steps) < 2:
        raise ScenarioError(source, "gait.n_steps", "an arc needs at least 2 steps (one stride)")
    return tuple(out)


def _multiple(x: float, base: float) -> bool:
    r = x / base
    return abs(r - round(r)) < 1e-6 and round(r) >= 1


def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate a TOML mapping and build a :class:`Scenario`.

    Raises
    ------
    ScenarioError
        Naming ``source`` and the offending key.
    """
    for key, value in data.items():
        if key in _TOP:
            problem = _TOP[key](value)
            if problem:
                raise ScenarioError(source, key, f"{problem}, got {value!r}")
        elif key == "pushes":
            if not isinstance(value, list):
                raise ScenarioError(source, "pushes", "must be an array of tables [[pushes]]")
        elif key in _SCHEMA:
            if not isinstance(value, dict):
                raise ScenarioError(source, key, "must be a table")
            _check_table(source, f"{key}.", value, _SCHEMA[key])
        else:
            valid = [*_TOP, *_SCHEMA, "pushes"]
            raise ScenarioError(source, key, f"unknown key (valid: {', '.join(valid)})")

    def section(name: str) -> dict[str, Any]:
        return dict(data.get(name, {}))

    gait_d = section("gait")
    steps: list[Footstep] = []
    for i, fs in enumerate(gait_d.pop("footsteps", [])):
        if not isinstance(fs, dict):
            raise ScenarioError(source, f"gait.footsteps[{i}]", "must be a table {side, x, y}")
        _check_table(source, f"gait.footsteps[{i}].", fs, _FOOTSTEP_SCHEMA)
        missing = {"side", "x", "y"} - set(fs)
        if missing:
            raise ScenarioError(
                source, f"gait.footsteps[{i}]", f"missing {', '.join(sorted(missing))}"
            )
        yaw = math.radians(float(fs.get("yaw", 0.0)))
        steps.append(Footstep(fs["side"], float(fs["x"]), float(fs["y"]), yaw))
    segments = _segments(source, gait_d)
    pushes: list[Push] = []
    for i, p in enumerate(data.get("pushes", [])):
        if not isinstance(p, dict):
            raise ScenarioError(source, f"pushes[{i}]", "must be a table")
        _check_table(source, f"pushes[{i}].", p, _PUSH_SCHEMA)
        if "window" not in p:
            raise ScenarioError(source, f"pushes[{i}].window", "missing")
        pushes.append(
            Push(
                window=p["window"],
                velocity=tuple(map(float, p.get("velocity", (0.0, 0.0)))),
                acceleration=tuple(map(float, p.get("acceleration", (0.0, 0.0)))),
            )
        )

    def floats(d: dict[str, Any]) -> dict[str, Any]:
        return {
            k: (
                float(v)
                if isinstance(v, int)
                and not isinstance(v, bool)
                and k not in {"n_steps", "windows", "n_intervals"}
                else v
            )
            for k, v in d.items()
        }

    sampling_d = floats(section("sampling"))
    if "intervals" in sampling_d:
        sampling_d["intervals"] = tuple(float(v) for v in sampling_d["intervals"])
    name = data.get("name", Path(source).stem if source else "scenario")
    sc = Scenario(
        name=name,
        description=data.get("description", ""),
        robot=Robot(**floats(section("robot"))),
        gait=Gait(**floats(gait_d), footsteps=tuple(steps), segments=segments),
        mpc=_mpc(section("mpc"), floats),
        sampling=Sampling(**sampling_d),
        run=Run(**floats(section("run"))),
        pushes=tuple(pushes),
        baseline=Baseline(**floats(section("baseline"))),
        source=source,
    )
    _check_consistency(sc, source, set(section("sampling")))
    return sc


def _mpc(d: dict[str, Any], floats: Callable[[dict[str, Any]], dict[str, Any]]) -> MPC:
    """The [mpc] table as :class:`MPC` (lists of numbers as tuples of floats)."""
    d = floats(d)
    if "velocity_ref" in d:
        d["velocity_ref"] = tuple(float(v) for v in d["velocity_ref"])
    if "reach" in d:
        d["reach"] = tuple((float(p[0]), float(p[1])) for p in d["reach"])
    return MPC(**d)


def _check_free_steps(sc: Scenario, source: str) -> None:
    """Free footsteps: constant sampling, and a convex ``reach`` that keeps the feet apart."""
    m, r = sc.mpc, sc.robot
    if m.footsteps != "free":
        return
    if sc.sampling.scheme != "constant":
        raise ScenarioError(
            source,
            "sampling.scheme",
            f"mpc.footsteps = 'free' needs the 'constant' scheme, got {sc.sampling.scheme!r}",
        )
    pts = m.reach
    n = len(pts)
    turns = [
        (pts[(i + 1) % n][0] - pts[i][0]) * (pts[(i + 2) % n][1] - pts[(i + 1) % n][1])
        - (pts[(i + 1) % n][1] - pts[i][1]) * (pts[(i + 2) % n][0] - pts[(i + 1) % n][0])
        for i in range(n)
    ]
    if not (all(c > 1e-12 for c in turns) or all(c < -1e-12 for c in turns)):
        raise ScenarioError(
            source, "mpc.reach", "must be the vertices of a convex polygon, in order"
        )
    width = r.foot_width - 2 * r.margin
    low = min(p[1] for p in pts)
    if low < width - _TOL:
        raise ScenarioError(
            source,
            "mpc.reach",
            f"reaches y = {low} m from the other foot, closer than the foot width {width} m:"
            " the feet could overlap",
        )


def _check_consistency(sc: Scenario, source: str, sampling_keys: set[str]) -> None:
    """Cross-key checks: timing on the sampling grid, feet that do not overlap."""
    r, g, s, m = sc.robot, sc.gait, sc.sampling, sc.mpc
    if r.foot_length - 2 * r.margin <= 0 or r.foot_width - 2 * r.margin <= 0:
        raise ScenarioError(source, "robot.margin", "leaves an empty foot rectangle")
    base = s.control_dt
    if s.scheme == "constant":
        if not _multiple(m.preview, s.period):
            raise ScenarioError(
                source,
                "mpc.preview",
                f"{m.preview} s is not a multiple of sampling.period = {s.period} s",
            )
    elif s.scheme == "fast":
        if not _multiple(s.period, s.control_period):
            raise ScenarioError(
                source,
                "sampling.control_period",
                f"sampling.period = {s.period} s is not a multiple of {s.control_period} s",
            )
        if not _multiple(m.preview, s.period):
            raise ScenarioError(
                source,
                "mpc.preview",
                f"{m.preview} s is not a multiple of sampling.period = {s.period} s",
            )
    else:
        for T in s.intervals:
            if not _multiple(T, base):
                raise ScenarioError(
                    source,
                    "sampling.intervals",
                    f"{T} s is not a multiple of the smallest interval {base} s",
                )
        if not _multiple(m.preview, base):
            raise ScenarioError(
                source,
                "mpc.preview",
                f"{m.preview} s is not a multiple of the smallest interval {base} s",
            )
        lo, hi = s.n_intervals * min(s.intervals), s.n_intervals * max(s.intervals)
        if not lo - _TOL <= m.preview <= hi + _TOL:
            raise ScenarioError(
                source,
                "sampling.n_intervals",
                f"{s.n_intervals} intervals from {list(s.intervals)} cannot sum to the preview {m.preview} s",
            )
    grid = s.control_dt if s.scheme != "fast" else s.period
    for key in ("single_support", "double_support", "initial_double_support"):
        if not _multiple(getattr(g, key), grid):
            raise ScenarioError(
                source,
                f"gait.{key}",
                f"{getattr(g, key)} s is not a multiple of the sampling grid {grid} s",
            )
    if not _multiple(sc.run.settle, s.control_dt) and sc.run.settle > 0:
        raise ScenarioError(
            source,
            "run.settle",
            f"{sc.run.settle} s is not a multiple of the control period {s.control_dt} s",
        )
    # feet must not overlap: side by side at the start, and each consecutive pair
    width = r.foot_width - 2 * r.margin
    if g.step_width < width - _TOL:
        raise ScenarioError(
            source,
            "gait.step_width",
            f"{g.step_width} m is narrower than the foot ({width} m): the feet overlap",
        )
    if g.footsteps and (g.segments or g.path == "arc"):
        key = "gait.segment" if g.segments else "gait.path"
        raise ScenarioError(
            source, key, "a path plan and explicit [[gait.footsteps]] exclude each other"
        )
    _check_overlaps(sc, source)
    _check_free_steps(sc, source)
    for i, p in enumerate(sc.pushes):
        if p.window >= sc.run.windows:
            raise ScenarioError(
                source,
                f"pushes[{i}].window",
                f"{p.window} is past the last recorded window {sc.run.windows - 1}",
            )


def _check_overlaps(sc: Scenario, source: str) -> None:
    """Each landing's foot must not overlap the other foot on the ground (rotated rectangles)."""
    r, g = sc.robot, sc.gait
    width = r.foot_width - 2 * r.margin
    length = r.foot_length - 2 * r.margin
    prev = {
        "left": Footstep("left", 0.0, g.step_width / 2),
        "right": Footstep("right", 0.0, -g.step_width / 2),
    }
    strides = g.strides()
    for i, fs in enumerate(g.landings()):
        other = prev["left" if fs.side == "right" else "right"]
        a = rectangle_corners(fs.x, fs.y, fs.yaw, length, width)
        b = rectangle_corners(other.x, other.y, other.yaw, length, width)
        if rectangles_overlap(a, b):
            if g.footsteps:
                key = f"gait.footsteps[{i}]"
            elif g.segments:
                run, seen = 0, strides[0].n_steps
                while run < len(strides) - 1 and i >= seen:
                    run += 1
                    seen += strides[run].n_steps
                key = f"gait.segment[{run}]"
            else:
                key = "gait.turn" if g.path == "arc" else "gait.step_length"
            raise ScenarioError(
                source,
                key,
                f"the {fs.side} foot of landing {i} at ({fs.x:.4g}, {fs.y:.4g}, yaw "
                f"{math.degrees(fs.yaw):.4g} deg) overlaps the other foot at "
                f"({other.x:.4g}, {other.y:.4g}, yaw {math.degrees(other.yaw):.4g} deg)",
            )
        prev[fs.side] = fs


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name, or any TOML file by path.

    Raises
    ------
    ScenarioError
        Unknown name (the message lists the built-in ones), unreadable file,
        TOML syntax error, or a validation error.
    """
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = SCENARIO_DIR / f"{name_or_path}.toml"
        if not path.exists():
            raise ScenarioError(
                str(name_or_path),
                "scenario",
                f"unknown scenario (built-in: {', '.join(builtin_scenarios())})",
            )
    source = str(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(source, "file", "no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "toml", f"not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ScenarioError(source, "file", "not a text (UTF-8) file, so not TOML") from None
    except OSError as exc:
        raise ScenarioError(source, "file", f"cannot be read ({exc.strerror or exc})") from None
    return parse_scenario(data, source)


def builtin_scenarios() -> list[str]:
    """Names of the scenario files shipped in ``scenarios/``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def to_toml(sc: Scenario) -> str:
    """The fully resolved scenario as TOML text (every default written out)."""

    def fmt(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list | tuple):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return repr(v)

    lines = [f"name = {fmt(sc.name)}", f"description = {fmt(sc.description)}", ""]
    for sect in ("robot", "gait", "mpc", "sampling", "run", "baseline"):
        d = asdict(getattr(sc, sect))
        steps = d.pop("footsteps", None) if sect == "gait" else None
        segments = d.pop("segments", None) if sect == "gait" else None
        lines.append(f"[{sect}]")
        lines += [f"{k} = {fmt(v)}" for k, v in d.items()]
        lines.append("")
        for fs in steps or ():
            fs["yaw"] = math.degrees(fs["yaw"])  # degrees in TOML
            lines += ["[[gait.footsteps]]", *(f"{k} = {fmt(v)}" for k, v in fs.items()), ""]
        for seg in segments or ():
            lines += ["[[gait.segment]]", *(f"{k} = {fmt(v)}" for k, v in seg.items()), ""]
    for p in sc.pushes:
        lines += ["[[pushes]]", *(f"{k} = {fmt(v)}" for k, v in asdict(p).items()), ""]
    return "\n".join(lines)
