"""MotionLimiter: the one path from any target to a bus, once per control cycle.

Per `update(target_rad)`:

1. Non-finite targets are dropped: that joint keeps its last good target (counted; logged once
   per burst, not every cycle).
2. Targets are clamped into the joint's position limits.
3. Ruckig (online, jerk-limited, each joint on its own time-optimal profile) plans from the
   present state to the target under slightly narrowed velocity, acceleration and jerk limits.
   The community Ruckig does not plan around position limits, and a plan that starts while
   moving fast towards a limit can overshoot its target past that limit. So every new plan's
   position extrema are checked; a joint whose new plan would leave its range keeps its previous
   target, whose plan was checked when it was made (the previous plan continues, which is
   inside the range by induction; a plan from rest never overshoots).
4. A final guard works on what actually goes out: the positions sent at this control period and
   the finite differences of them (velocity = dp/dt, acceleration = dv/dt, jerk = da/dt). It
   picks, per joint, the jerk nearest to the planned one that keeps position, velocity,
   acceleration and jerk inside the true limits this cycle. Why it is needed: Ruckig's guarantee
   holds for its continuous trajectory from a state inside the limits; it cannot hold when the
   state is already outside (a limit lowered at run time, numerical round-off at the bound,
   a plan Ruckig refuses), and the bus sees samples, not the continuous curve. If no jerk
   satisfies all four (only from a state the planner would never leave behind), position wins
   over velocity over acceleration over jerk, and `stats.guard_unmet` counts it.

The planner uses limits narrowed by `PLANNER_MARGIN` so that the guard has room and, in normal
operation, changes nothing.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, OutputParameter, Result, Ruckig, RuckigError, Synchronization

from gesture_robot.control.limits import JointLimits
from gesture_robot.description import RobotDescription
from gesture_robot.errors import SafetyError
from gesture_robot.ranges import CONTROL_RATE_RANGE_HZ, control_period_ok, control_period_range_s

log = logging.getLogger(__name__)

#: Ruckig plans with limits scaled by this: the guard's slack for round-off and replanning.
PLANNER_MARGIN = 0.995
#: Relative tolerance within which the guard accepts the planner's sample unchanged.
_ACCEPT_REL_TOL = 1e-9
_PLAN_OK = (Result.Working, Result.Finished)
#: Plans may touch a limit by this much (rad) of numerical dust; see `_leaving_range`.
_EXTREMA_SLACK_RAD = 1e-9


@dataclass(frozen=True)
class LimiterOutput:
    """What may go to a bus this cycle, (n,) float64 each: rad, rad/s, rad/s^2.

    Velocity and acceleration are the finite differences of the commanded positions at the
    control period, the quantities the limits are enforced on.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass
class LimiterStats:
    cycles: int = 0
    dropped_targets: int = 0       # non-finite target values replaced by the last good one
    clamped_targets: int = 0       # target values outside the position limits
    rejected_plans: int = 0        # joints whose new plan would have left the position range
    planner_errors: int = 0        # cycles where Ruckig returned an error
    guard_corrections: int = 0     # joint-cycles where the guard changed the planner's sample
    guard_unmet: int = 0           # joint-cycles where not every limit could be met (see module doc)


class MotionLimiter:
    """Jerk-limited, limit-enforcing command filter for n joints at a fixed control period.

    `robot` is a `RobotDescription` (limits from its file) or a `JointLimits`.
    `initial_positions` (n,) is where the joints are now (e.g. read from the bus); non-finite
    entries fall back to the rest pose (or the middle of the range), and values outside the
    limits are clamped, both logged. The state starts at rest there.
    """

    def __init__(self, robot: RobotDescription | JointLimits, control_period_s: float,
                 initial_positions: np.ndarray | None = None):
        if not control_period_ok(control_period_s):
            shortest, longest = control_period_range_s()
            raise SafetyError(f"control period {control_period_s} s is outside {shortest:g}..{longest:g} s; "
                              f"use a control rate between {CONTROL_RATE_RANGE_HZ[0]:g} and "
                              f"{CONTROL_RATE_RANGE_HZ[1]:g} Hz")
        self.limits = (JointLimits.from_robot(robot) if isinstance(robot, RobotDescription) else robot).validate()
        self.control_period_s = float(control_period_s)
        self.n = self.limits.size
        fallback = robot.rest_pose if isinstance(robot, RobotDescription) else \
            0.5 * (self.limits.pos_min + self.limits.pos_max)
        self.stats = LimiterStats()
        self._otg = Ruckig(self.n, self.control_period_s)
        self._inp = InputParameter(self.n)
        self._out = OutputParameter(self.n)
        self._inp.synchronization = Synchronization.No
        self._inp.max_velocity = (self.limits.vel_max * PLANNER_MARGIN).tolist()
        self._inp.max_acceleration = (self.limits.acc_max * PLANNER_MARGIN).tolist()
        self._inp.max_jerk = (self.limits.jerk_max * PLANNER_MARGIN).tolist()
        # (3, n) bounds on |velocity|, |acceleration|, |jerk| of the samples, with round-off slack.
        self._rate_bounds = np.stack((self.limits.vel_max, self.limits.acc_max, self.limits.jerk_max)) \
            * (1.0 + _ACCEPT_REL_TOL)
        self._in_burst = False
        self.reset(fallback if initial_positions is None else initial_positions, fallback)

    # ----------------------------------------------------------------------------------- state
    def reset(self, positions: np.ndarray, fallback: np.ndarray | None = None) -> None:
        """Restart at rest at `positions` (n,) (clamped into limits; non-finite -> fallback)."""
        positions = self._as_vector(positions, "initial positions")
        fallback = 0.5 * (self.limits.pos_min + self.limits.pos_max) if fallback is None else fallback
        bad = ~np.isfinite(positions)
        if bad.any():
            log.warning("limiter: present position unknown for %s; assuming %s",
                        [self.limits.name(i) for i in np.flatnonzero(bad)], np.round(fallback[bad], 3).tolist())
            positions = np.where(bad, fallback, positions)
        clamped = np.clip(positions, self.limits.pos_min, self.limits.pos_max)
        outside = np.flatnonzero(clamped != positions)
        if outside.size:
            log.warning("limiter: %s start outside their limits; commanding from the nearest limit",
                        [self.limits.name(i) for i in outside])
        self.position = clamped.astype(np.float64)
        self.velocity = np.zeros(self.n)
        self.acceleration = np.zeros(self.n)
        self._last_target = self.position.copy()
        self._planned_target = self.position.copy()
        self._sync_planner(self.position, self.velocity, self.acceleration)

    def _sync_planner(self, position: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> None:
        self._inp.current_position = position.tolist()
        self._inp.current_velocity = velocity.tolist()
        self._inp.current_acceleration = acceleration.tolist()
        self._inp.target_position = self._planned_target.tolist()

    def _as_vector(self, values: np.ndarray, what: str) -> np.ndarray:
        array = np.asarray(values, dtype=np.float64)
        if array.shape != (self.n,):
            raise SafetyError(f"limiter: {what} have shape {array.shape}, expected ({self.n},) in robot joint order")
        return array

    # ------------------------------------------------------------------------------ one cycle
    def update(self, target_rad: np.ndarray) -> LimiterOutput:
        """One control cycle: target (n,) rad, anything -> the command that may go to the bus."""
        target = self._clean_target(self._as_vector(target_rad, "targets"))
        candidate = self._plan(target)
        position = self._guard(candidate)
        self.stats.cycles += 1
        # Copies: a caller changing its command in place must not change the limiter's state.
        return LimiterOutput(position.copy(), self.velocity.copy(), self.acceleration.copy())

    def _clean_target(self, target: np.ndarray) -> np.ndarray:
        finite = np.isfinite(target)
        if not finite.all():
            self.stats.dropped_targets += int(self.n - finite.sum())
            if not self._in_burst:
                log.warning("limiter: dropping non-finite targets for %s (holding their last target)",
                            [self.limits.name(i) for i in np.flatnonzero(~finite)])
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

    def _plan(self, target: np.ndarray) -> np.ndarray | None:
        """Ruckig's next sample (n,) towards `target`, or None when it has no valid plan."""
        self._inp.target_position = target.tolist()
        result = self._step_planner()
        if result in _PLAN_OK and not self._out.new_calculation:
            self._planned_target = target
            return np.array(self._out.new_position)
        leaving = self._leaving_range() if result in _PLAN_OK else np.ones(self.n, dtype=bool)
        if leaving.any():
            self.stats.rejected_plans += int(leaving.sum())
            target = np.where(leaving, self._planned_target, target)
            self._inp.target_position = target.tolist()
            result = self._step_planner()
        if result not in _PLAN_OK:
            self.stats.planner_errors += 1
            log.debug("limiter: ruckig returned %s; the guard brakes instead", result)
            return None
        self._planned_target = target
        return np.array(self._out.new_position)

    def _step_planner(self) -> Result:
        """One Ruckig update; its exceptions (invalid state, e.g. non-finite) count as an error result."""
        try:
            return self._otg.update(self._inp, self._out)
        except RuckigError as exc:
            log.debug("limiter: ruckig refused the input: %s", str(exc).splitlines()[0] if str(exc) else exc)
            return Result.Error

    def _leaving_range(self) -> np.ndarray:
        """(n,) bool: joints whose freshly computed plan leaves [pos_min, pos_max]."""
        extrema = self._out.trajectory.position_extrema
        low = np.array([e.min for e in extrema])
        high = np.array([e.max for e in extrema])
        # Round-off in Ruckig's extrema (~1e-15) must not count as leaving: a joint resting at its
        # limit would otherwise never be allowed to move away. The guard clamps such dust.
        slack = _EXTREMA_SLACK_RAD
        return (low < self.limits.pos_min - slack) | (high > self.limits.pos_max + slack)

    # ---------------------------------------------------------------------------------- guard
    def _guard(self, candidate: np.ndarray | None) -> np.ndarray:
        """Enforce all four limits on the commanded samples; returns the position to send."""
        dt = self.control_period_s
        p0, v0, a0 = self.position, self.velocity, self.acceleration
        planned = candidate is not None
        if candidate is None:
            candidate = p0  # no plan this cycle: ask to stop here; the guard turns that into limited braking
        velocity = (candidate - p0) / dt
        acceleration = (velocity - v0) / dt
        jerk = (acceleration - a0) / dt
        # Fast path (every cycle in normal operation): the planner's sample is inside every limit.
        accepted = ((np.abs(np.stack((velocity, acceleration, jerk))) <= self._rate_bounds).all(axis=0)
                    & (candidate >= self.limits.pos_min) & (candidate <= self.limits.pos_max))
        position = candidate
        if not accepted.all():
            low, high, unmet = self._allowed_jerk(p0, v0, a0)
            rebuilt = p0 + (v0 + (a0 + np.clip(jerk, low, high) * dt) * dt) * dt
            position = np.clip(np.where(accepted, candidate, rebuilt), self.limits.pos_min, self.limits.pos_max)
            self.stats.guard_corrections += int((~accepted).sum())
            self.stats.guard_unmet += int((unmet & ~accepted).sum())
            velocity = (position - p0) / dt
            acceleration = (velocity - v0) / dt
        self.position, self.velocity, self.acceleration = position, velocity, acceleration
        if planned:
            self._out.pass_to_input(self._inp)
        else:
            self._sync_planner(position, velocity, acceleration)
        if planned and not accepted.all():
            # Corrected joints continue from what was actually sent (their finite-difference state).
            self._inp.current_position = np.where(accepted, self._inp.current_position, position).tolist()
            self._inp.current_velocity = np.where(accepted, self._inp.current_velocity, velocity).tolist()
            self._inp.current_acceleration = np.where(accepted, self._inp.current_acceleration, acceleration).tolist()
        return position

    def _allowed_jerk(self, p0: np.ndarray, v0: np.ndarray, a0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per joint, the jerk interval [low, high] keeping this cycle's sample inside every limit.

        Each limit gives an interval on the jerk j (p = p0 + (v0 + (a0 + j dt) dt) dt). They are
        intersected in priority order position, velocity, acceleration, jerk; a lower-priority
        interval that does not overlap is skipped (nearest end kept) and reported in `unmet`.
        """
        dt, lim = self.control_period_s, self.limits
        intervals = (
            ((((lim.pos_min - p0) / dt - v0) / dt - a0) / dt, (((lim.pos_max - p0) / dt - v0) / dt - a0) / dt),
            (((-lim.vel_max - v0) / dt - a0) / dt, ((lim.vel_max - v0) / dt - a0) / dt),
            ((-lim.acc_max - a0) / dt, (lim.acc_max - a0) / dt),
            (-lim.jerk_max, lim.jerk_max),
        )
        low, high = intervals[0]
        unmet = np.zeros(self.n, dtype=bool)
        for c_low, c_high in intervals[1:]:
            overlap = (c_low <= high) & (c_high >= low)
            unmet |= ~overlap
            new_low = np.where(overlap, np.maximum(low, c_low), np.where(c_low > high, high, low))
            new_high = np.where(overlap, np.minimum(high, c_high), np.where(c_low > high, high, low))
            low, high = new_low, new_high
        return low, high, unmet
