"""MotionLimiter: the one path from any target to a bus, once per control cycle.

Per `update(target_rad)`:

1. Non-finite targets are dropped: that joint keeps its last good target (counted; logged once
   per burst, not every cycle).
2. Targets are clamped into the joint's position limits.
3. Ruckig (online, jerk-limited, each joint on its own time-optimal profile) plans from the
   present state to the target under slightly narrowed velocity, acceleration and jerk limits;
   a joint whose new plan would overshoot its position range keeps its previous target
   (`control.planner`).
4. A final guard works on what actually goes out: the positions sent and the real times they
   were sent at. Its velocity, acceleration and jerk are the divided differences over those times
   (v = dp/h over the last interval h, a = 2 (v - v_prev) / (h + h_prev),
   j = 3 (a - a_prev) / (h + h_prev + h_prev2)); at a uniform period they are the plain finite
   differences dp/dt, dv/dt, da/dt, and by the mean value theorem any trajectory whose
   derivatives stay inside the limits gives samples whose divided differences do too, at
   whatever times it is sampled. Each is affine in the new position, so every limit is an
   interval of positions; the guard intersects them and picks, per joint, the position nearest
   to the planner's. Why it is needed: Ruckig's guarantee holds for its continuous trajectory
   from a state inside the limits; it cannot hold when the state is already outside (a limit
   lowered at run time, round-off at the bound, a plan Ruckig refuses, a write that left late),
   and the bus sees samples, not the continuous curve. If the intervals do not all overlap
   (only from a state the planner would never leave behind), position wins over velocity over
   acceleration over jerk, and `stats.guard_unmet` counts it.

Time: `update(target, now_s)` plans the command that leaves at `now_s` (the caller's clock), so a
step after a late cycle is bounded by the real time since the previous command was sent, not by
the nominal period. Ruckig samples its trajectory that far ahead. When the command left at
another time than planned, `sent_at(sent_s)` says so; when it never left (the bus refused it),
`not_sent()` takes it back, so the next step is measured from what the servos really have.
Without `now_s` every command is taken to leave one nominal period after the previous one.

The planner uses limits narrowed by `planner.PLANNER_MARGIN` so that the guard has room and, in normal
operation, changes nothing.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from gesture_robot.control.limits import JointLimits
from gesture_robot.control.planner import JointPlanner, position_bounds
from gesture_robot.description import RobotDescription
from gesture_robot.errors import SafetyError
from gesture_robot.ranges import CONTROL_RATE_RANGE_HZ, control_period_ok, control_period_range_s

log = logging.getLogger(__name__)

#: Round-off (rad, relative to the position) within which the guard accepts the planner's sample
#: unchanged: even over the shortest control period the ranges allow (1 ms), 1e-9 of a position
#: of a few rad is a few rad/s^3 of jerk, far below any limit.
_ACCEPT_REL_TOL = 1e-9
#: A joint re-seeded this little past a limit (rad: a servo's tick rounding) is not logged as outside.
_OUTSIDE_LOG_SLACK_RAD = 5e-3
#: Two commands closer than this (s) cannot be told apart by any servo bus (one byte at 1 Mbps
#: is 10 us); a caller that tries has a clock or scheduling fault, reported as a SafetyError.
MIN_INTERVAL_S = 1e-5
#: A servo tracks each goal within about a period; after this many periods without a command it
#: has reached the last one and stopped, and the next step is bounded as a step from rest (one
#: period long), not as part of a motion spread over the gap. Three periods leave room for one
#: late cycle followed by a skipped one (the control loop never writes sooner than half a
#: period after a write).
HOLD_GAP_PERIODS = 3.0


@dataclass(frozen=True)
class LimiterOutput:
    """What may go to a bus this cycle, (n,) float64 each: rad, rad/s, rad/s^2.

    Velocity and acceleration are the divided differences of the commanded positions over their
    send times (at a uniform period: the finite differences), the quantities the limits are
    enforced on.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass
class LimiterStats:
    cycles: int = 0
    dropped_targets: int = 0  # non-finite target values replaced by the last good one
    clamped_targets: int = 0  # target values outside the position limits
    rejected_plans: int = 0  # joints whose new plan would have left the position range
    planner_errors: int = 0  # cycles where Ruckig returned an error
    guard_corrections: int = 0  # joint-cycles where the guard changed the planner's sample
    guard_unmet: int = 0  # joint-cycles where not every limit could be met (see module doc)


class MotionLimiter:
    """Jerk-limited, limit-enforcing command filter for n joints, nominally one command per
    `control_period_s`, bounded at the times commands really leave (module docstring).

    `robot` is a `RobotDescription` (limits from its file) or a `JointLimits`.
    `initial_positions` (n,) is where the joints are now (e.g. read from the bus); non-finite
    entries fall back to the rest pose (or the middle of the range), and a joint outside its
    limits starts where it is and is brought inside by a planned move (`position_bounds`), both
    logged. The state starts at rest there.
    """

    def __init__(
        self,
        robot: RobotDescription | JointLimits,
        control_period_s: float,
        initial_positions: np.ndarray | None = None,
    ):
        if not control_period_ok(control_period_s):
            shortest, longest = control_period_range_s()
            raise SafetyError(
                f"control period {control_period_s} s is outside {shortest:g}..{longest:g} s; "
                f"use a control rate between {CONTROL_RATE_RANGE_HZ[0]:g} and "
                f"{CONTROL_RATE_RANGE_HZ[1]:g} Hz"
            )
        self.limits = (JointLimits.from_robot(robot) if isinstance(robot, RobotDescription) else robot).validate()
        self.control_period_s = float(control_period_s)
        #: After this long without a command the servos are taken to stand at the last one.
        self.hold_gap_s = HOLD_GAP_PERIODS * self.control_period_s
        self.n = self.limits.size
        fallback = (
            robot.rest_pose
            if isinstance(robot, RobotDescription)
            else 0.5 * (self.limits.pos_min + self.limits.pos_max)
        )
        self.stats = LimiterStats()
        self._planner = JointPlanner(self.limits, self.control_period_s)
        self._in_burst = False
        self.reset(fallback if initial_positions is None else initial_positions, fallback)

    # ----------------------------------------------------------------------------------- state
    def reset(self, positions: np.ndarray, fallback: np.ndarray | None = None, at_s: float | None = None) -> None:
        """Restart at rest at `positions` (n,) (non-finite -> fallback; outside the limits too, see
        `position_bounds`), as if
        held there since before `at_s` (the caller's clock; None: one period before the next
        update). Use it wherever the servos may not be where the last command was: at start,
        after a reconnect, after a power loss."""
        positions = self._as_vector(positions, "initial positions")
        fallback = 0.5 * (self.limits.pos_min + self.limits.pos_max) if fallback is None else fallback
        bad = ~np.isfinite(positions)
        if bad.any():
            log.warning(
                "limiter: present position unknown for %s; assuming %s",
                [self.limits.name(i) for i in np.flatnonzero(bad)],
                np.round(fallback[bad], 3).tolist(),
            )
            positions = np.where(bad, fallback, positions)
        self._warn_outside(positions, "start")
        self.position = positions.astype(np.float64)
        self.velocity = np.zeros(self.n)
        self.acceleration = np.zeros(self.n)
        #: When the state's command left (caller's clock; None until known) and the two intervals
        #: before it (s): a joint at rest has "held" its position for nominal periods.
        self.last_sent_s: float | None = None if at_s is None else float(at_s)
        #: True while `last_sent_s` is no command that left but where the servos are taken to have
        #: stood since (the start, a re-seed of every joint): one period before the next command,
        #: so when that command is not sent the next one is anchored one period before itself.
        self._anchored = at_s is None
        self._intervals_s = (self.control_period_s, self.control_period_s)
        self._undo: tuple[Any, ...] | None = None
        self._bounded_from: tuple[Any, ...] = (self.position, self.velocity, self.last_sent_s, self.control_period_s)
        self._last_target = self.position.copy()
        self._planner.reset(self.position, self.velocity, self.acceleration)

    def reseed(self, positions: np.ndarray, at_s: float | None = None) -> None:
        """Joints with a finite entry in `positions` (n,) restart at rest there (outside their
        limits too: `position_bounds`), as if held since before `at_s`; NaN entries keep their state. For servos found
        elsewhere than commanded: after a reconnect, a servo that lost power."""
        positions = self._as_vector(positions, "present positions")
        known = np.isfinite(positions)
        if not known.any():
            return
        seed = np.where(known, positions, self.position)
        self._warn_outside(np.where(known, positions, np.nan), "are re-seeded")
        self.position = np.where(known, seed, self.position)
        self.velocity = np.where(known, 0.0, self.velocity)
        self.acceleration = np.where(known, 0.0, self.acceleration)
        self._last_target = np.where(known, seed, self._last_target)
        self._planner.reseed(known, seed)
        if known.all():
            self._intervals_s = (self.control_period_s, self.control_period_s)
            self.last_sent_s = None if at_s is None else float(at_s) - self.control_period_s
            self._anchored = True
        self._undo = None
        log.debug(
            "limiter: re-seeded %s",
            "every joint" if known.all() else [self.limits.name(i) for i in np.flatnonzero(known)],
        )

    def _warn_outside(self, positions: np.ndarray, when: str) -> None:
        slack = _OUTSIDE_LOG_SLACK_RAD
        outside = np.flatnonzero((positions < self.limits.pos_min - slack) | (positions > self.limits.pos_max + slack))
        if outside.size:
            log.warning(
                "limiter: %s %s outside their limits; moving them inside with a planned, limited move",
                [self.limits.name(i) for i in outside],
                when,
            )

    def _as_vector(self, values: np.ndarray, what: str) -> np.ndarray:
        array = np.asarray(values, dtype=np.float64)
        if array.shape != (self.n,):
            raise SafetyError(f"limiter: {what} have shape {array.shape}, expected ({self.n},) in robot joint order")
        return array

    # ------------------------------------------------------------------------------ one cycle
    def update(self, target_rad: np.ndarray, now_s: float | None = None) -> LimiterOutput:
        """One control cycle: target (n,) rad, anything -> the command that may leave at `now_s`.

        `now_s` (seconds, the caller's clock) is when the command will be sent; the step is
        bounded by the time since the previous command was sent. None: one nominal period later.
        """
        target = self._clean_target(self._as_vector(target_rad, "targets"))
        previous_s, elapsed_s = self._since_last_sent(now_s)
        # The state before this command, taken before any hold below: when this command is not
        # sent, the next one must find the gap again from the last command that really left, not
        # from a hold anchored one period before this attempt (that hold would let the next step
        # be bounded as one from rest over two periods, where the servo stood since the gap).
        undo = (
            self.position,
            self.velocity,
            self.acceleration,
            None if self._anchored else self.last_sent_s,
            self._intervals_s,
            self._planner.saved(),
        )
        if now_s is not None and elapsed_s > self.hold_gap_s:  # (no `now_s`: one period, never a gap)
            # No command for a while: the servos reached the last one and stand still there. A
            # servo executes a goal at its own speed, not over the gap, so the next step is
            # bounded as a step from rest one period long.
            self.reseed(self.position.copy(), None)
            self.last_sent_s = float(now_s) - self.control_period_s
            elapsed_s = self.control_period_s
        self._undo = undo
        #: What this command was bounded from (after any hold): `sent_at` re-measures from it.
        self._bounded_from = (self.position, self.velocity, self.last_sent_s, self._intervals_s[0])
        candidate = self._plan(target, elapsed_s)
        position = self._guard(candidate, elapsed_s)
        self.last_sent_s = (previous_s + elapsed_s) if now_s is None else float(now_s)
        self._anchored = False
        self.stats.cycles += 1
        # Copies: a caller changing its command in place must not change the limiter's state.
        return LimiterOutput(position.copy(), self.velocity.copy(), self.acceleration.copy())

    def _since_last_sent(self, now_s: float | None) -> tuple[float, float]:
        """When the previous command left (one period before `now_s` when unknown, and so
        recorded) and the seconds since (the nominal period without `now_s`)."""
        if self.last_sent_s is None:
            self.last_sent_s = (0.0 if now_s is None else float(now_s)) - self.control_period_s
        if now_s is None:
            return self.last_sent_s, self.control_period_s
        elapsed = float(now_s) - self.last_sent_s
        if not np.isfinite(elapsed) or elapsed < MIN_INTERVAL_S:
            raise SafetyError(
                f"limiter: a command at {now_s} s is {elapsed * 1e3:.3f} ms after the previous one "
                f"(at {self.last_sent_s} s); the caller must not send faster than every "
                f"{MIN_INTERVAL_S * 1e3:g} ms"
            )
        return self.last_sent_s, elapsed

    def sent_at(self, sent_s: float) -> None:
        """The last command left at `sent_s` rather than the `now_s` it was planned for: the next
        step is bounded from there (its own velocity and acceleration as they really were)."""
        if self._undo is None or self.last_sent_s is None or sent_s == self.last_sent_s:
            return
        p_prev, v_prev, previous_s, h1 = self._bounded_from
        interval = float(sent_s) - previous_s
        if not np.isfinite(interval) or interval < MIN_INTERVAL_S:
            return
        self.velocity = (self.position - p_prev) / interval
        self.acceleration = 2.0 * (self.velocity - v_prev) / (interval + h1)
        self._intervals_s = (interval, h1)
        self.last_sent_s = float(sent_s)
        # The planner continues from the command as it really left (`_velocity_at_last_sample`).
        planner_velocity = _velocity_at_last_sample(self.velocity, self.acceleration, interval)
        self._planner.continue_at(planner_velocity, self.acceleration)

    def not_sent(self) -> None:
        """The last command never reached the bus: return to the state before it, so the next step
        is measured from what was last really sent."""
        if self._undo is None:
            return
        (
            self.position,
            self.velocity,
            self.acceleration,
            self.last_sent_s,
            self._intervals_s,
            planner_state,
        ) = self._undo
        self._anchored = self.last_sent_s is None
        self._planner.restore(planner_state)
        self._undo = None

    def _clean_target(self, target: np.ndarray) -> np.ndarray:
        finite = np.isfinite(target)
        if not finite.all():
            self.stats.dropped_targets += int(self.n - finite.sum())
            if not self._in_burst:
                log.warning(
                    "limiter: dropping non-finite targets for %s (holding their last target)",
                    [self.limits.name(i) for i in np.flatnonzero(~finite)],
                )
            self._in_burst = True
            target = np.where(finite, target, self._last_target)
        elif self._in_burst:
            self._in_burst = False
            log.info("limiter: targets finite again (%d values dropped so far)", self.stats.dropped_targets)
        inside = (target >= self.limits.pos_min) & (target <= self.limits.pos_max)
        if not inside.all():
            self.stats.clamped_targets += int(self.n - inside.sum())
            target = np.clip(target, self.limits.pos_min, self.limits.pos_max)
        self._last_target = target
        return target

    def _plan(self, target: np.ndarray, elapsed_s: float) -> np.ndarray | None:
        """The planner's sample (n,) towards `target` for a command `elapsed_s` after the last, or
        None when it has no valid plan (counted in the stats)."""
        sample, rejected, failed = self._planner.plan(target, elapsed_s, self.position)
        self.stats.rejected_plans += rejected
        self.stats.planner_errors += int(failed)
        return sample

    # ---------------------------------------------------------------------------------- guard
    def _guard(self, candidate: np.ndarray | None, h: float) -> np.ndarray:
        """Enforce all four limits on the command leaving `h` s after the previous one."""
        p0, v0, a0 = self.position, self.velocity, self.acceleration
        h1, h2 = self._intervals_s
        planned = candidate is not None
        if candidate is None:
            candidate = p0  # no plan this cycle: ask to stop here; the guard turns that into limited braking
        low, high, unmet = _allowed_positions(self.limits, p0, v0, a0, h, h1, h2)
        pos_low, pos_high = position_bounds(self.limits, p0)
        # Fast path (every cycle in normal operation): the planner's sample is inside every interval.
        slack = _ACCEPT_REL_TOL * (np.abs(p0) + 1.0)
        accepted = (
            (candidate >= low - slack) & (candidate <= high + slack) & (candidate >= pos_low) & (candidate <= pos_high)
        )
        position = candidate
        if not accepted.all():
            position = np.where(accepted, candidate, np.clip(candidate, low, high))
            position = np.clip(position, pos_low, pos_high)
            self.stats.guard_corrections += int((~accepted).sum())
            self.stats.guard_unmet += int((unmet & ~accepted).sum())
        velocity = (position - p0) / h
        acceleration = 2.0 * (velocity - v0) / (h + h1)
        planner_velocity = _velocity_at_last_sample(velocity, acceleration, h)
        self.position, self.velocity, self.acceleration = position, velocity, acceleration
        self._intervals_s = (h, h1)
        # Corrected joints continue from what was actually sent (`_velocity_at_last_sample`).
        self._planner.continue_from(planned, accepted, position, planner_velocity, acceleration)
        return position


def _velocity_at_last_sample(velocity: np.ndarray, acceleration: np.ndarray, h: float) -> np.ndarray:
    """The velocity at the newest of three samples (last interval h) of the parabola through
    them: p'(x2) = f[x1,x2] + f[x0,x1,x2] (x2 - x1) = v + a h / 2 (Newton's form), with v and a
    the guard's divided differences (its acceleration is that parabola's). The planner continues
    from this state where the guard changed a command or a command left late: the divided
    difference v itself is the slope half an interval back, and a planner fed it every other
    cycle brakes late (measured under a loaded machine's jitter: a homing move overshot its target
    by 0.6 rad into the joint limit, where the position limit then stopped it at 5x the
    acceleration limit)."""
    return velocity + 0.5 * acceleration * h


def _allowed_positions(
    lim: JointLimits, p0: np.ndarray, v0: np.ndarray, a0: np.ndarray, h: float, h1: float, h2: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per joint, the interval [low, high] of next positions inside every limit.

    With v = (p - p0) / h, a = 2 (v - v0) / (h + h1), j = 3 (a - a0) / (h + h1 + h2), each
    limit bounds p to an interval. They are intersected in priority order position,
    velocity, acceleration, jerk; a lower-priority interval that does not overlap is skipped
    (nearest end kept) and reported in `unmet`.
    """
    half_span, third_span = 0.5 * (h + h1), (h + h1 + h2) / 3.0

    def from_velocity(v_low: np.ndarray, v_high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return p0 + v_low * h, p0 + v_high * h

    def from_acceleration(a_low: np.ndarray, a_high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return from_velocity(v0 + a_low * half_span, v0 + a_high * half_span)

    intervals = (
        position_bounds(lim, p0),
        from_velocity(-lim.vel_max, lim.vel_max),
        from_acceleration(-lim.acc_max, lim.acc_max),
        from_acceleration(a0 - lim.jerk_max * third_span, a0 + lim.jerk_max * third_span),
    )
    low, high = intervals[0]
    unmet = np.zeros(p0.size, dtype=bool)
    for c_low, c_high in intervals[1:]:
        overlap = (c_low <= high) & (c_high >= low)
        unmet |= ~overlap
        new_low = np.where(overlap, np.maximum(low, c_low), np.where(c_low > high, high, low))
        new_high = np.where(overlap, np.minimum(high, c_high), np.where(c_low > high, high, low))
        low, high = new_low, new_high
    return low, high, unmet
