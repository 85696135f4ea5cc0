"""A dataset's usual limb extremes kept inside a robot's soft knees: each limb's swing scaled per robot.

The robot files' gains were set on the published Trinity model's motion, whose arms move little;
real motion capture swings them further (arms raised overhead, elbows bent past a small robot's
range), and the soft limits alone then hold a joint pressed against its limit. A mapping's
`[neutral.limbs]` (`neutral.LimbSpread`: each limb direction's usual direction and, per bearing
around it, the 98th percentile of its swing from there, from the dataset) says how far that
skeleton's motion usually goes. Per robot, `LimbRanges.calibrate` walks each limb from the usual
pose (every limb at its usual direction) out to its reach at each bearing, in `WALK_STEPS` steps,
on the robot's own solver (warm-started, as real motion arrives there), and notes how far it gets
before a joint of its chain (the torso's, the arm's) passes `KNEE_DEPTH` into its soft knee: the
limb's scale at that bearing (1 where it gets all the way). A forearm is walked from the usual pose, again
together with its upper arm out to the upper arm's (scaled) reach at each bearing, and again from its
upper arm held there (`compress` leaves an upper arm whose scale is 1 at its whole swing while it
scales the forearm): where the elbow also serves the hand's place (a 3-joint arm), a raised upper arm
bends it further. An elbow that bends either way (OP3's, range +-1.885 rad:
`ChainSolver.two_way_elbows`) shows a forearm direction on two bends, mirrored about the upper arm,
and the warm-started solve keeps to the one it is on; motion can take it onto the other, where the
same swing may bend the elbow further (a frame of tests/test_retarget_limb_range.py's widened motion:
the right elbow solved at -2.04 rad on one bend, +1.76 on the other, its limit 1.885). So every walk
is made again with those elbows turned over and held on their other bend (`ChainSolver.bends_held`:
at the usual pose OP3's other bend is no resting place, the solve drifts back through the straight
arm, but motion keeps it there): a limb's scale is the least either bend gives, which holds the
elbow in its knee on whichever bend the solve takes.

`compress` then scales each frame's swing of each limb from its usual direction by the scale for
the swing's bearing (interpolated between the two nearest), before the solve: the usual pose is
shown as it is, every limb keeps its bearing, and the dataset's usual extremes land in the knees,
off the limits; the frames past them (about 2 % per bearing) go on into the knee's tanh
(`soft_limits`), not onto the limit. A forearm is swung in its upper arm's frame and rides on the
upper arm's scaled swing; the palm turns with the forearm. The head has its own spread
(`neutral.head_spread_rad`, `chain_solver`).

Per frame this is a few dozen float operations per limb, in plain Python floats (numpy's per-call
cost dominates on 3-vectors, as in `human_pose`); a limb whose scales are all 1 is not touched.
The walk (0.5-0.6 s CPU a robot, 1.4-1.6 s on OP3's two bends) runs once per robot file, model, mapping
and code: its scales are kept on disk (`limb_range_cache`), so a process's start reads them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from gesture_robot.retarget.chain_solver import ChainSolver
from gesture_robot.retarget.human_pose import ArmDirections, HumanDirections
from gesture_robot.retarget.limb_range_cache import calibration_key, default_limb_range_cache
from gesture_robot.retarget.neutral import BEARINGS, LimbSpread, swing_axes
from gesture_robot.retarget.soft_limits import SoftLimits

#: The walk out to each bearing's reach, in this many equal steps of the swing (each a warm-started solve).
WALK_STEPS = 4
#: Solves of one pose at most while it settles, and the change (rad) at which it has.
SETTLE_SOLVES = 2
SETTLED_RAD = 1e-3
#: How far past the soft knee (in margins) the dataset's usual extremes land: 1, the linear angle at
#: the hard limit itself, which the knee's tanh shows tanh(1) = 0.76 margins past the knee, 0.24
#: margins (0.036 rad at the robot files' 0.15) short of the limit, still off it; the frames beyond
#: have 0.68 margins more before they come within 0.01 rad. At the knee itself (0), a limb whose
#: usual pose is near its knee had every swing that way shrunk though none reached the limit, and
#: one whose usual pose is just past it none. Real motion capture (bvhtoolbox 0.1.3's test takes on
#: PyPI): a Mixamo take's right arm on the NAO-like robot, segment correlation 0.98 at 0 -> 0.94, at
#: 1 0.98; a MoCapBank take (torso bent 0.66 rad forward; NAO's RShoulderPitch 1.94 rad as usual, its
#: knee 1.94): RShoulderPitch at its limit in 13.6 % of frames at 0, none at 1.
KNEE_DEPTH = 1.0
#: An upper arm's reach below this (rad) at a bearing: its forearm is not walked again with it.
HELD_MIN_RAD = 0.05
#: Which chain's joints judge a limb's swing.
CHAIN_OF = {"spine": "torso", "left_upper": "left_arm", "left_fore": "left_arm"}
CHAIN_OF |= {"right_upper": "right_arm", "right_fore": "right_arm"}
#: Limbs walked together (their chains are apart: an arm is matched in the frame it hangs from), the
#: upper arms and spine first, then the forearms (`_scales`).
PASSES = (("spine", "left_upper", "right_upper"), ("left_fore", "right_fore"))
_STEP_RAD = 2.0 * math.pi / BEARINGS

Vector = tuple[float, float, float]


@dataclass(frozen=True)
class _Limb:
    """One limb's usual direction, the first of its swing axes and its scale per bearing."""

    direction: Vector
    axes: tuple[Vector, Vector]
    scales: tuple[float, ...]  # (BEARINGS + 1,): per bearing, the first repeated at the end

    @property
    def identity(self) -> bool:
        return all(s >= 1.0 for s in self.scales)

    def scale(self, bearing: float) -> float:
        """The scale for a swing towards `bearing` (rad, from the first swing axis), between the nearest two."""
        at = (bearing % (2.0 * math.pi)) / _STEP_RAD
        k = min(int(at), BEARINGS - 1)
        share = at - k
        return (1.0 - share) * self.scales[k] + share * self.scales[k + 1]

    def compress(self, unit: Vector) -> Vector:
        """A unit direction with its swing from the usual direction scaled for its bearing."""
        n, (a, b) = self.direction, self.axes
        cos = _dot(unit, n)
        across = (unit[0] - cos * n[0], unit[1] - cos * n[1], unit[2] - cos * n[2])
        sin = math.sqrt(_dot(across, across))
        if sin < 1e-9:
            return unit
        angle = math.atan2(sin, cos) * self.scale(math.atan2(_dot(across, b), _dot(across, a)))
        c, s = math.cos(angle), math.sin(angle) / sin
        return (c * n[0] + s * across[0], c * n[1] + s * across[1], c * n[2] + s * across[2])


def _limb(spread: LimbSpread, scales: np.ndarray) -> _Limb:
    return _Limb(spread.direction, _axes(spread.direction), tuple(float(s) for s in (*scales, scales[0])))


def _envelope(spread: LimbSpread, bearing: int) -> np.ndarray:
    """(2,) the swing (rad, along the swing axes) out to the reach at bearing index `bearing`."""
    angle = bearing * _STEP_RAD
    return spread.reach_rad[bearing] * np.array([math.cos(angle), math.sin(angle)])


#: Calibrations already made or read in this process, by `limb_range_cache.calibration_key`.
_CALIBRATED: dict[str, dict[str, np.ndarray]] = {}


class LimbRanges:
    """Each limb's swing scales on one robot, and the per-frame scaling (`compress`)."""

    def __init__(self, limbs: dict[str, _Limb]):
        self.limbs = limbs

    @property
    def scales(self) -> dict[str, tuple[float, ...]]:
        """Per limb its scale at each of the `BEARINGS` bearings (what the calibration found)."""
        return {name: limb.scales[:BEARINGS] for name, limb in self.limbs.items()}

    @classmethod
    def calibrate(cls, solver: ChainSolver, soft: SoftLimits, spreads: tuple[LimbSpread, ...]) -> "LimbRanges":
        """The scales on `solver`'s robot for a skeleton's limb spreads (a limb whose chain the robot
        lacks, or a forearm without its upper arm, is left out); the solver is restarted after."""
        chains = solver.robot.chains
        given = {s.limb: s for s in spreads}
        framed = {name for name in given if not name.endswith("_fore") or name.replace("_fore", "_upper") in given}
        by_name = {name: s for name, s in given.items() if name in framed and CHAIN_OF[name] in chains}
        key = calibration_key(solver, soft, tuple(by_name.values()))
        if key not in _CALIBRATED:
            _CALIBRATED[key] = _stored_or_walked(key, solver, soft, by_name)
        return cls({name: _limb(by_name[name], scales) for name, scales in _CALIBRATED[key].items()})

    def compress(self, human: HumanDirections) -> HumanDirections:
        """One frame's directions with each calibrated limb's swing scaled (the solve comes after)."""
        spine = human.spine
        limb = self.limbs.get("spine")
        if spine is not None and limb is not None and not limb.identity:
            spine = np.array(limb.compress(tuple(spine.tolist())))
        return replace(human, spine=spine, left=self._arm(human.left, "left"), right=self._arm(human.right, "right"))

    def _arm(self, arm: ArmDirections, side: str) -> ArmDirections:
        upper_limb, fore_limb = self.limbs.get(f"{side}_upper"), self.limbs.get(f"{side}_fore")
        if arm.upper is None or upper_limb is None:
            return arm
        if upper_limb.identity and (fore_limb is None or fore_limb.identity):
            return arm
        given: Vector = tuple(arm.upper.tolist())
        upper = upper_limb.compress(given)
        if arm.fore is None:
            return replace(arm, upper=np.array(upper))
        # The forearm in the upper arm's frame (its swing from the usual direction taken back, as
        # `neutral_fit` measured it), scaled there, and carried by the upper arm's scaled swing.
        usual = upper_limb.direction
        fore_given: Vector = tuple(arm.fore.tolist())
        local = _turn(given, usual, fore_given)
        if fore_limb is not None:
            local = fore_limb.compress(local)
        fore = _turn(usual, upper, local)
        across = arm.across
        if across is not None:
            across = np.array(_turn(fore_given, fore, tuple(across.tolist())))
        return replace(arm, upper=np.array(upper), fore=np.array(fore), across=across)


def _dot(a: Vector, b: Vector) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vector, b: Vector) -> Vector:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _turn(a: Vector, b: Vector, v: Vector) -> Vector:
    """`v` turned by the smallest rotation taking unit `a` onto unit `b`, as `neutral.rotations_between`
    (v + w x v + w x (w x v) / (1 + a.b), w = a x b; where b is opposite, a half turn about the first
    of `swing_axes(a)`, which is the same axis for a and -a)."""
    c = _dot(a, b)
    if c < -1.0 + 1e-9:
        h = swing_axes(np.array(a))[0].tolist()
        k = h[0] * v[0] + h[1] * v[1] + h[2] * v[2]
        return (2.0 * k * h[0] - v[0], 2.0 * k * h[1] - v[1], 2.0 * k * h[2] - v[2])
    w = _cross(a, b)
    wv = _cross(w, v)
    wwv = _cross(w, wv)
    f = 1.0 / (1.0 + c)
    return (v[0] + wv[0] + f * wwv[0], v[1] + wv[1] + f * wwv[1], v[2] + wv[2] + f * wwv[2])


# ---------------------------------------------------------------------- calibration
def _stored_or_walked(
    key: str, solver: ChainSolver, soft: SoftLimits, spreads: dict[str, LimbSpread]
) -> dict[str, np.ndarray]:
    """The scales from the user's cache (`limb_range_cache`), else walked on the solver and stored there."""
    cache = default_limb_range_cache()
    stored = cache.load(key, set(spreads)) if cache is not None else None
    if stored is not None:
        return stored
    walked = _scales(solver, soft, spreads)
    if cache is not None:
        cache.store(key, walked)
    return walked


def _scales(solver: ChainSolver, soft: SoftLimits, spreads: dict[str, LimbSpread]) -> dict[str, np.ndarray]:
    """Per limb its scale (BEARINGS,) at each bearing, walked on the solver; the solver is restarted after.

    The spine and upper arms are walked from the usual pose; each forearm from there alone, and
    together with its upper arm towards the upper arm's (scaled) reach at every bearing, its scale
    the least share either gets: on an arm whose elbow also serves the hand's place (OP3's three
    joints) or sets the bend's plane about the upper arm (NAO's elbow yaw), a raised upper arm
    leaves the forearm less room. Walked together, both extremes are scaled alike into the knee,
    not the forearm's alone into what room the upper arm's extreme leaves (none, where that is at
    the knee already). But the per-frame scaling leaves an upper arm whose own scale is 1 at its whole
    swing while it scales the forearm, a pose the walk together never made (there the forearm at
    share s had its upper arm at s): so each forearm is walked once more from its upper arm held at
    that (scaled) reach. Where an elbow bends either way, all of it again with the elbow held on its
    other bend, each scale the least of the two; there every solve starts at least as far bent as the
    usual pose (`_settle`'s `bent`): the other bend has no resting place at the usual pose, the held
    solve is pressed at straight (its step points back to the usual bend), and walked on from there
    (as fead9b7 did) it stayed straight and found nothing, though motion that came onto that bend
    through the straight arm bends it past the limit at the same poses (OP3's left elbow +2.0 rad)."""
    start = solver.initial
    centre = _settle(solver, _pose(spreads, {}), start)
    walked = [_scales_from(solver, soft, spreads, centre)]
    # The other bend of each elbow that bends either way, held there: the usual pose with those
    # elbows turned over, settled and walked from as above.
    rows = list(solver.two_way_elbows)
    if rows:
        other = {row: -1.0 if centre[row] >= 0.0 else 1.0 for row in rows}
        flipped = centre.copy()
        flipped[rows] = -centre[rows]
        # Each solve there starts at least as far into the held bend as the usual pose is bent: the other
        # bend has no resting place at the usual pose, so the held solve is pressed at straight, where the
        # step points back to the usual bend; started there, the walk saw only the straight arm.
        bent = {row: float(flipped[row]) for row in rows}
        with solver.bends_held(other):
            other_centre = _settle(solver, _pose(spreads, {}), flipped, bent)
            walked.append(_scales_from(solver, soft, spreads, other_centre, bent))
    solver.restart(start)
    return {name: np.min([w[name] for w in walked], axis=0) for name in spreads}


def _scales_from(
    solver: ChainSolver,
    soft: SoftLimits,
    spreads: dict[str, LimbSpread],
    centre: np.ndarray,
    bent: dict[int, float] | None = None,
) -> dict[str, np.ndarray]:
    """Per limb its scale (BEARINGS,) at each bearing, each walk starting at the raw angles `centre`: the
    upper arms and spine; the forearms alone, with each upper arm's reach walked along, and from each
    upper arm held at its reach (`_scales`)."""
    found = {name: np.ones(BEARINGS) for name in spreads}
    uppers = [n for n in PASSES[0] if n in spreads]
    for b in range(BEARINGS):
        for name, reached in _walk(solver, soft, spreads, uppers, b, centre, {}, bent=bent).items():
            found[name][b] = reached
    fores = [n for n in PASSES[1] if n in spreads]
    walks: list[dict[str, np.ndarray]] = [{}] if fores else []
    for along in (_upper_reach(spreads, found, b) for b in range(BEARINGS) if fores):
        if any(float(np.hypot(*s)) >= HELD_MIN_RAD for s in along.values()):
            walks.append(along)
    for along in walks:
        for b in range(BEARINGS):
            for name, reached in _walk(solver, soft, spreads, fores, b, centre, along, bent=bent).items():
                found[name][b] = min(found[name][b], reached)
    for along in walks[1:]:
        uppers_at = {n.replace("_fore", "_upper"): s for n, s in along.items()}
        held = _settle(solver, _pose(spreads, uppers_at), centre, bent)
        for b in range(BEARINGS):
            for name, reached in _walk(solver, soft, spreads, fores, b, held, {}, uppers_at, bent).items():
                found[name][b] = min(found[name][b], reached)
    return found


def _upper_reach(spreads: dict[str, LimbSpread], found: dict[str, np.ndarray], bearing: int) -> dict[str, np.ndarray]:
    """Per forearm, its upper arm's swing at the upper arm's scaled reach towards `bearing`."""
    return {
        f"{side}_fore": found[f"{side}_upper"][bearing] * _envelope(spreads[f"{side}_upper"], bearing)
        for side in ("left", "right")
        if f"{side}_fore" in spreads
    }


def _pose(spreads: dict[str, LimbSpread], swings: dict[str, np.ndarray]) -> HumanDirections:
    """Every limb at its usual direction but those in `swings`; a forearm rides on its upper arm."""

    def direction(name: str) -> Vector | None:
        if name not in spreads:
            return None
        usual = spreads[name].direction
        return _swung(usual, swings[name]) if name in swings else usual

    def arm(side: str) -> ArmDirections:
        upper, fore = direction(f"{side}_upper"), direction(f"{side}_fore")
        if upper is not None and fore is not None:
            fore = _turn(spreads[f"{side}_upper"].direction, upper, fore)
        return ArmDirections(_array(upper), _array(fore), None, None)

    return HumanDirections(np.eye(3), _array(direction("spine")), None, arm("left"), arm("right"))


def _array(v: Vector | None) -> np.ndarray | None:
    return None if v is None else np.array(v)


@functools.lru_cache(maxsize=64)
def _axes(direction: Vector) -> tuple[Vector, Vector]:
    first, second = (tuple(float(c) for c in axis) for axis in swing_axes(np.array(direction)))
    return first, second  # type: ignore[return-value]


def _swung(direction: Vector, swing_rad: np.ndarray) -> Vector:
    """`direction` swung by (2,) along its swing axes (`neutral.swung`, in floats: it runs per walk step)."""
    (a, b), s0, s1 = _axes(direction), float(swing_rad[0]), float(swing_rad[1])
    angle = math.hypot(s0, s1)
    if angle < 1e-12:
        return direction
    c, k = math.cos(angle), math.sin(angle) / angle
    return tuple(c * n + k * (s0 * x + s1 * y) for n, x, y in zip(direction, a, b))  # type: ignore[return-value]


def _walk(
    solver: ChainSolver,
    soft: SoftLimits,
    spreads: dict[str, LimbSpread],
    names: list[str],
    bearing: int,
    centre: np.ndarray,
    along: dict[str, np.ndarray],
    held: dict[str, np.ndarray] | None = None,
    bent: dict[int, float] | None = None,
) -> dict[str, float]:
    """Per limb of `names` (walked together) the share of the way from the usual pose (raw angles
    `centre`) to its reach at `bearing` that its chain's joints stay inside `KNEE_DEPTH` (its upper
    arm walked along the same share of the swing `along` gives it, if any; or, `held` given, its
    upper arm held at the swing `held` gives it throughout, `centre` settled there; each solve started
    as `_settle`'s `bent` says); 1 where it gets there, and where the start is already outside (nothing
    to keep)."""
    robot = solver.robot
    rows = {n: np.array([robot.index(j) for j in robot.chains[CHAIN_OF[n]]], dtype=np.intp) for n in names}
    low, high = soft.pos_min + (1.0 - KNEE_DEPTH) * soft.margin, soft.pos_max - (1.0 - KNEE_DEPTH) * soft.margin
    ends = {n: _envelope(spreads[n], bearing) for n in names}
    before = soft.linear(centre)
    reached = {n: 1.0 for n in names}
    active = [n for n in names if _inside(before[rows[n]], low[rows[n]], high[rows[n]])]
    angles = centre
    for step in range(1, WALK_STEPS + 1):
        if not active:
            break
        share = step / WALK_STEPS
        shares = {n: share if n in active else reached[n] for n in names}
        swings = {n: shares[n] * ends[n] for n in names}
        swings |= {n.replace("_fore", "_upper"): shares[n] * s for n, s in along.items() if n in shares}
        swings |= held or {}
        angles = _settle(solver, _pose(spreads, swings), angles, bent)
        after = soft.linear(angles)
        for n in list(active):
            r = rows[n]
            if not _inside(after[r], low[r], high[r]):
                reached[n] = share - (1.0 - _crossing(before[r], after[r], low[r], high[r])) / WALK_STEPS
                active.remove(n)
        before = after
    return reached


def _settle(
    solver: ChainSolver, pose: HumanDirections, start: np.ndarray, bent: dict[int, float] | None = None
) -> np.ndarray:
    """The raw angles (n,) the solver settles on for one pose held still, walking there from `start`
    (each elbow row of `bent` started at least as far bent as the angle given, on its side)."""
    if bent:
        start = start.copy()
        for row, angle in bent.items():
            start[row] = math.copysign(max(abs(float(start[row])), abs(angle)), angle)
    solver.restart(start)
    angles = start
    for _ in range(SETTLE_SOLVES):
        solved = solver.solve(pose)
        settled = float(np.abs(solved - angles).max()) < SETTLED_RAD
        angles = solved
        solver.restart(angles)
        if settled:
            break
    return angles


def _inside(values: np.ndarray, low: np.ndarray, high: np.ndarray) -> bool:
    return bool(((values >= low - 1e-9) & (values <= high + 1e-9)).all())


def _crossing(before: np.ndarray, after: np.ndarray, low: np.ndarray, high: np.ndarray) -> float:
    """The share (0..1) of the step from `before` (inside the knees) to `after` at which the first joint leaves."""
    share = 1.0
    for b, a, lo, hi in zip(before.tolist(), after.tolist(), low.tolist(), high.tolist()):
        if a > hi and a > b:
            share = min(share, (hi - b) / (a - b))
        elif a < lo and a < b:
            share = min(share, (b - lo) / (b - a))
    return max(0.0, share)
