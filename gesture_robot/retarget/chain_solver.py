"""Generic retargeting onto any robot's chains: limb directions matched on the robot's own model.

Per frame, the human's directions (`human_pose.HumanDirections`) become the robot's raw joint
angles (robot order, before the soft limits):

- arms and torso: one damped least-squares solve (Levenberg-Marquardt steps
  dq = (J^T J + damping^2 I)^-1 J^T (target - u)) on MuJoCo's own Jacobians (`mj_jac`,
  `mj_jacBody`) of the robot's model, warm-started from the previous frame, over every direction
  at once: per arm the upper arm, the forearm and, where both sides have it, the across-the-palm
  direction, each in the frame of the body the arm hangs from, and the hand's reach (those
  directions along an arm of the speaker's proportions, so a 3-joint arm puts its hand where
  the speaker's is); the torso's up axis follows the spine. Directions only, so the robot's size and
  proportions do not matter (scale-free).
- head: a skeleton gives the head a direction, not a turn about itself, so each head joint takes
  the tilt about its own axis: a joint about the side axis the forward tilt, one about the
  forward axis the sideways tilt, and a pan joint (about up) the sideways tilt where the head
  has no roll joint (NAO's convention, `nao_kinematics`).
- hands (`left_hand`, `right_hand` chains): the finger curl's openness 0..1 over the joint's range.

Joints in no chain, and anything whose direction is undefined in a frame, hold their previous
value (at first the value that maps onto the rest pose). The solve's box is each joint's range
taken back through the robot file's gain and offset and widened by `SOLVE_WIDEN_RAD` (the soft
limits then fit it into the range without freezing at a limit), keeping the sign of a joint
whose range lies on one side of zero, which picks the branch (NAO's ElbowRoll fixes ElbowYaw).
An elbow whose range lies either side (OP3's, `two_way_elbows`) has two bends for a forearm
direction; the warm start keeps the bend it is on, and it changes bend only through the straight
arm, never by a jump (`bends_held` keeps it on one: the limb-range calibration walks both).
Deterministic: the same frames give the same angles.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from gesture_robot.description import RobotDescription
from gesture_robot.retarget.body_points import DISTINCT_POINT_M, BodyPoint, arm_points, chain_parent_body
from gesture_robot.retarget.direction_problem import AxisSpec, DirectionProblem, ElbowSpec, SegmentSpec
from gesture_robot.retarget.human_pose import ArmDirections, HumanDirections
from gesture_robot.retarget.soft_limits import SoftLimits

#: How far past the robot's range (in the human's terms) the solve may go (rad): with NAO's elbow
#: gain 0.7 enough for the published model's elbow flexion of 2.4 rad on a 1.5446 rad elbow, and
#: small enough that a shoulder cannot roll past pi/2 onto the mirrored branch of its solutions.
SOLVE_WIDEN_RAD = 1.0
#: The largest change of any joint in one step (rad): a trust region, so a far first frame walks
#: to its solution instead of jumping into another branch.
MAX_STEP_RAD = 0.4
#: The warm start's extrapolation of the last frame's change, at most (rad per joint).
MAX_EXTRAPOLATION_RAD = 0.2
#: Levenberg-Marquardt damping (on unit-vector residuals): holds joints a pose leaves undefined
#: (a straight elbow's yaw) and keeps steps short near singular poses.
DAMPING = 0.05
#: A weak pull towards the rest pose (in the human's terms): among poses that match the directions
#: about equally (a 3-joint arm cannot show every forearm; a straight elbow's yaw), the one nearer
#: rest wins, so the solve keeps to the branch the robot rests in. Its bias on a reachable pose is
#: of the order of REST_PULL^2 x (distance from rest), below 1e-3 rad.
REST_PULL = 0.002
#: Weights of the matched directions: the upper arm (what a viewer reads first), the forearm, the
#: palm, the torso's up axis, the elbow's flexion (the cosine between upper arm and forearm) and the
#: hand's reach (the upper arm and forearm directions laid along an arm of the speaker's proportions,
#: the speaker's and the robot's alike: where the hand is, scale-free). An arm with fewer joints than a human's
#: (OP3's three: no turn about the upper arm) cannot show an upper arm hanging down with the forearm
#: forward, but it can put its hand where the speaker's is, bending its elbow as far; on an arm that
#: can show both segments every term is met at once, so the weights change nothing there (NAO, Poppy).
#: On a 3-joint arm they are the trade between the upper arm and the hand: its elbow bends in the plane
#: of the shoulder's side axis, so a hand put exactly where the speaker's is in front of the chest lifts
#: the elbow out to the side (OP3 with reach 3 / upper 1 / forearm 0.55: upper arm 7-28 deg off the
#: speaker's, median per arm, on the published and the default model's motion for recorded speech).
#: Upper arm and reach 2, forearm 0.3 keep the upper arm within 4-15 deg and the hand's place within
#: 1-11 deg (median) of the NAO-like robot's (retarget/quality.py, tests/test_retarget_quality.py).
WEIGHTS = {"upper": 2.0, "fore": 0.3, "across": 0.5, "torso": 1.0, "flexion": 0.75, "reach": 2.0}
#: Steps per frame at most, and the step size (rad) below which the solve has converged: the steps
#: shrink at least tenfold each near the solution, so after one of 1e-3 rad the error left is ~1e-4 rad,
#: far inside the 0.01 rad the analytic IK is held to (tests/test_retarget_generic.py).
MAX_STEPS = 12
CONVERGED_STEP_RAD = 1e-3
#: After a step shorter than this (rad) the next step reuses the Jacobian (its change over the step
#: is of the step's order, so the chord step still contracts quickly) and only the values are new.
REUSE_JACOBIAN_BELOW_RAD = 0.05
#: A head direction closer than this to horizontal (its up component / length) is undefined.
HEAD_UP_MIN = 0.05


@dataclass(eq=False)
class _Direction:
    """One matched direction: from `a` to `b` (or, `axis_body` set, that body's z axis), in
    the frame of `frame_body`, moved by the solve columns `columns`."""

    columns: np.ndarray
    dofs: np.ndarray
    frame_body: int
    a: BodyPoint | None = None
    b: BodyPoint | None = None
    axis_body: int = -1
    weight: float = 1.0


class ChainSolver:
    """Raw robot angles (n,) per frame from `HumanDirections`, on the robot's model."""

    def __init__(
        self,
        robot: RobotDescription,
        soft_limits: SoftLimits,
        initial_rad: np.ndarray,
        head_spread_rad: tuple[float, float] | None = None,
    ):
        import mujoco

        from gesture_robot.sim.body_model import compile_body_model

        self._mj = mujoco
        self.robot = robot
        self.model = compile_body_model(robot)
        self.data = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, self.data)
        ids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in robot.joint_names]
        self._joint_ids = ids
        self._qpos = np.array([self.model.jnt_qposadr[j] for j in ids], dtype=np.intp)
        self._dof = np.array([self.model.jnt_dofadr[j] for j in ids], dtype=np.intp)
        self.angles = np.asarray(initial_rad, dtype=np.float64).copy()
        self._rest = self.angles.copy()
        self._low, self._high = self._solve_box(soft_limits)
        self._solved = np.array(
            sorted(robot.index(n) for c in ("torso", "left_arm", "right_arm") for n in robot.chains.get(c, ())),
            dtype=np.intp,
        )
        self._previous: np.ndarray | None = None
        self._problems: dict[tuple[int, ...], DirectionProblem] = {}
        self._directions: dict[str, list[_Direction]] = {}
        self._build_directions()
        self.two_way_elbows = self._two_way_elbows()
        self._head = self._head_axes()
        self._head_scale = self._head_scales(soft_limits, head_spread_rad)

    # ------------------------------------------------------------------ set-up
    def _solve_box(self, soft: SoftLimits) -> tuple[np.ndarray, np.ndarray]:
        gain = np.where(np.abs(soft.gain) > 1e-9, soft.gain, 1.0)
        low = soft.rest + (soft.pos_min - soft.rest - soft.offset) / gain - SOLVE_WIDEN_RAD
        high = soft.rest + (soft.pos_max - soft.rest - soft.offset) / gain + SOLVE_WIDEN_RAD
        low = np.where(soft.pos_min >= 0.0, np.maximum(low, 0.0), low)
        high = np.where(soft.pos_max <= 0.0, np.minimum(high, 0.0), high)
        return np.maximum(low, -math.pi), np.minimum(high, math.pi)

    def _columns(self, chain: str) -> tuple[np.ndarray, np.ndarray]:
        rows = [self.robot.index(n) for n in self.robot.chains[chain]]
        columns = np.array([int(np.flatnonzero(self._solved == r)[0]) for r in rows], dtype=np.intp)
        return columns, self._dof[rows]

    def _build_directions(self) -> None:
        chains = self.robot.chains
        if "torso" in chains:
            columns, dofs = self._columns("torso")
            ids = [self._joint_ids[self.robot.index(n)] for n in chains["torso"]]
            self._directions["torso"] = [
                _Direction(
                    columns,
                    dofs,
                    chain_parent_body(self.model, ids),
                    axis_body=int(self.model.jnt_bodyid[ids[-1]]),
                    weight=WEIGHTS["torso"],
                )
            ]
        for chain in ("left_arm", "right_arm"):
            if chain not in chains:
                continue
            columns, dofs = self._columns(chain)
            ids = [self._joint_ids[self.robot.index(n)] for n in chains[chain]]
            points = arm_points(self.robot, chain, self.model, self.data, ids)
            frame = chain_parent_body(self.model, ids)
            found = [
                _Direction(columns, dofs, frame, points["shoulder"], points["elbow"], weight=WEIGHTS["upper"]),
                _Direction(columns, dofs, frame, points["forearm"], points["wrist"], weight=WEIGHTS["fore"]),
            ]
            if "index" in points:
                found.append(
                    _Direction(columns, dofs, frame, points["index"], points["pinky"], weight=WEIGHTS["across"])
                )
            self._directions[chain] = found

    def _two_way_elbows(self) -> tuple[int, ...]:
        """Robot rows of the arms' elbows that bend either way: where one hinge alone turns the forearm
        and not the upper arm and its range lies either side of zero (OP3's +-1.885 rad), a forearm
        direction has two bends, mirrored about the upper arm, and the solve keeps to the one it is on
        (NAO's elbow turns with two joints, its roll one-way; Poppy's bends one way)."""
        rows = []
        for chain in ("left_arm", "right_arm"):
            if chain not in self._directions:
                continue
            elbow = self._directions[chain][0].b
            assert elbow is not None
            rows_below = [self.robot.index(n) for n in self.robot.chains[chain]]
            rows_below = [r for r in rows_below if self._turns_below(self._joint_ids[r], elbow)]
            if len(rows_below) != 1:
                continue
            row = rows_below[0]
            hinge = int(self.model.jnt_type[self._joint_ids[row]]) == int(self._mj.mjtJoint.mjJNT_HINGE)
            if hinge and self.robot.pos_min[row] < 0.0 < self.robot.pos_max[row]:
                rows.append(row)
        return tuple(rows)

    def _turns_below(self, joint_id: int, point: BodyPoint) -> bool:
        """Whether the joint leaves `point` where it is: its body hangs below the point's, or it is the
        point's body and turns about the point itself."""
        body = int(self.model.jnt_bodyid[joint_id])
        if body == point.body_id:
            anchor = self.model.jnt_pos[joint_id]
            return float(np.linalg.norm(anchor - point.offset)) <= DISTINCT_POINT_M
        while body > 0:
            body = int(self.model.body_parentid[body])
            if body == point.body_id:
                return True
        return False

    def _head_axes(self) -> list[tuple[int, int, float]]:
        """(robot row, axis 0 x / 1 y / 2 z, sign) of each head joint, in the frame it hangs from."""
        names = self.robot.chains.get("head", ())
        if not names:
            return []
        ids = [self._joint_ids[self.robot.index(n)] for n in names]
        parent = self.data.xmat[chain_parent_body(self.model, ids)].reshape(3, 3)
        out = []
        for name, joint_id in zip(names, ids):
            axis = parent.T @ self.data.xaxis[joint_id]
            k = int(np.argmax(np.abs(axis)))
            out.append((self.robot.index(name), k, float(np.sign(axis[k]))))
        return out

    @contextmanager
    def bends_held(self, bends: dict[int, float]) -> Iterator[None]:
        """Inside, each elbow (robot row) of `bends` keeps to one bend: its solve box cut at straight,
        to the side of the sign given (+1: angles >= 0, -1: <= 0); the whole box again after."""
        low, high = self._low.copy(), self._high.copy()
        for row, sign in bends.items():
            if sign > 0.0:
                self._low[row] = max(self._low[row], 0.0)
            else:
                self._high[row] = min(self._high[row], 0.0)
        try:
            yield
        finally:
            self._low, self._high = low, high

    @property
    def initial(self) -> np.ndarray:
        """The angles the solve started from (those that map onto the robot's rest)."""
        return self._rest.copy()

    def restart(self, angles: np.ndarray) -> None:
        """Forget the motion so far: the next frame starts from `angles` (n,), with no extrapolation."""
        self.angles = np.asarray(angles, dtype=np.float64).copy()
        self._previous = None

    # ------------------------------------------------------------------ per frame
    def solve(self, human: HumanDirections) -> np.ndarray:
        """One frame: the raw angles (n,) in robot order (warm-started from the last frame)."""
        targets = self._targets(human)
        if targets:
            self._least_squares(targets, human)
        self._solve_head(human.head)
        self._solve_hands(human)
        return self.angles.copy()

    def _targets(self, human: HumanDirections) -> list[tuple[_Direction, np.ndarray]]:
        found = []
        if "torso" in self._directions and human.spine is not None:
            found.append((self._directions["torso"][0], human.spine))
        for chain, arm in (("left_arm", human.left), ("right_arm", human.right)):
            for direction, wanted in zip(self._directions.get(chain, ()), (arm.upper, arm.fore, arm.across)):
                if wanted is not None:
                    found.append((direction, wanted))
        return found

    def _least_squares(self, targets: list[tuple[_Direction, np.ndarray]], human: HumanDirections) -> None:
        """Damped Gauss-Newton steps over every matched direction at once, inside the solve box."""
        segments = [(d, t) for d, t in targets if d.axis_body < 0]
        axes = [(d, t) for d, t in targets if d.axis_body >= 0]
        key = tuple(id(d) for d, _ in segments + axes)
        problem = self._problems.get(key)
        if problem is None:
            problem = self._problems[key] = self._problem([d for d, _ in segments], [d for d, _ in axes])
        wanted = np.array([t for _, t in segments]).reshape(-1, 3)
        shares = [self._upper_share(human, chain) for chain in self._elbow_chains([d for d, _ in segments])]
        target = problem.targets(wanted, np.array([t for _, t in axes]).reshape(-1, 3), np.array(shares))
        low, high = self._low[self._solved], self._high[self._solved]
        # Warm start: the last frame's solution moved on by its last change (smooth motion), that
        # change bounded so a jump in the input cannot throw the start into another branch.
        last = self.angles[self._solved]
        change = np.zeros_like(last) if self._previous is None else last - self._previous
        q = np.clip(last + np.clip(change, -MAX_EXTRAPOLATION_RAD, MAX_EXTRAPOLATION_RAD), low, high)
        self._previous = last.copy()
        damping = (DAMPING * DAMPING + REST_PULL * REST_PULL) * np.eye(q.size)
        rest_pull = REST_PULL * REST_PULL * self._rest[self._solved]
        change = math.inf
        for _ in range(MAX_STEPS):
            self._set(q)
            # After a short step the last Jacobian still holds (a chord step: the values alone are new).
            if change > REUSE_JACOBIAN_BELOW_RAD:
                values, jacobian = problem.evaluate(self.data)
                normal = jacobian.T @ jacobian + damping
            else:
                values = problem.values(self.data)
            step = np.linalg.solve(normal, jacobian.T @ (target - values) + rest_pull - REST_PULL * REST_PULL * q)
            step *= min(1.0, MAX_STEP_RAD / max(float(np.abs(step).max()), 1e-12))
            moved = np.clip(q + step, low, high)
            # Converged when the step actually taken is tiny (a joint pressed against the box moves no more).
            change, q = float(np.abs(moved - q).max()), moved
            if change < CONVERGED_STEP_RAD:
                break
        self.angles[self._solved] = q

    def _problem(self, segments: list[_Direction], axes: list[_Direction]) -> DirectionProblem:
        """The vectorised problem for one set of matched directions (built once per set, then reused)."""
        specs = []
        for d in segments:
            assert d.a is not None and d.b is not None
            specs.append(SegmentSpec(d.a, d.b, d.frame_body, d.columns, d.weight))
        rows = {id(d): k for k, d in enumerate(segments)}
        elbows = [
            ElbowSpec(rows[id(self._directions[chain][0])], rows[id(self._directions[chain][1])])
            for chain in self._elbow_chains(segments)
        ]
        return DirectionProblem(
            self.model,
            np.array(self._joint_ids, dtype=np.intp)[self._solved],
            specs,
            [AxisSpec(d.axis_body, d.frame_body, d.columns, d.weight) for d in axes],
            elbows,
            WEIGHTS,
        )

    def _elbow_chains(self, segments: list[_Direction]) -> list[str]:
        """The arms that have both their upper arm and forearm among `segments` this frame."""
        present = {id(d) for d in segments}
        return [
            chain
            for chain in ("left_arm", "right_arm")
            if len(self._directions.get(chain, ())) >= 2
            and id(self._directions[chain][0]) in present
            and id(self._directions[chain][1]) in present
        ]

    @staticmethod
    def _upper_share(human: HumanDirections, chain: str) -> float:
        arm = human.left if chain == "left_arm" else human.right
        return arm.upper_share if arm.upper_share is not None else 0.5

    def _set(self, q: np.ndarray) -> None:
        self.data.qpos[self._qpos[self._solved]] = q
        self._mj.mj_kinematics(self.model, self.data)

    def _head_scales(self, soft: SoftLimits, spread_rad: tuple[float, float] | None) -> dict[int, float]:
        """Per head joint (robot row) the share of the skeleton's head tilt it takes: 1, or less where
        the robot file's gain would carry the skeleton's spread (`neutral.py`) past the joint's soft knee."""
        scales = {row: 1.0 for row, _, _ in self._head}
        if spread_rad is None:
            return scales
        has_roll = any(axis == 0 for _, axis, _ in self._head)
        for row, axis, _ in self._head:
            spread = spread_rad[0] if axis == 1 else spread_rad[1] if axis == 0 or not has_roll else 0.0
            # The joint's angle for the neutral head (raw 0) and its room to either soft knee.
            centre = soft.rest[row] + soft.offset[row] - soft.gain[row] * soft.rest[row]
            room = min(soft.pos_max[row] - soft.margin[row] - centre, centre - soft.pos_min[row] - soft.margin[row])
            reach = abs(soft.gain[row]) * spread
            if reach > 1e-9 and room > 0.0:
                scales[row] = min(1.0, room / reach)
        return scales

    def _solve_head(self, d: np.ndarray | None) -> None:
        if d is None or not self._head or d[2] <= HEAD_UP_MIN:
            return
        forward_tilt, sideways_tilt = math.atan2(d[0], d[2]), math.atan2(d[1], d[2])
        has_roll = any(axis == 0 for _, axis, _ in self._head)
        for row, axis, sign in self._head:
            sign *= self._head_scale[row]
            if axis == 1:
                self.angles[row] = sign * forward_tilt
            elif axis == 0:
                self.angles[row] = -sign * sideways_tilt
            elif not has_roll:
                self.angles[row] = sign * sideways_tilt

    def _solve_hands(self, human: HumanDirections) -> None:
        for chain, arm in (("left_hand", human.left), ("right_hand", human.right)):
            self._open_hand(chain, arm)

    def _open_hand(self, chain: str, arm: ArmDirections) -> None:
        if arm.openness is None:
            return
        for name in self.robot.chains.get(chain, ()):
            joint = self.robot.joint(name)
            self.angles[self.robot.index(name)] = joint.min_rad + arm.openness * (joint.max_rad - joint.min_rad)
