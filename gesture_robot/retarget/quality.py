"""How well a robot's arms show the speaker's: the figures issue 20 judges retargeting by.

Per arm chain, over a motion (T frames):

- `segment_correlation`: what the arm's joints set, the speaker's against the robot's (the frame
  the arm hangs from), one vector per frame, correlated after removing each one's mean (1: the
  robot's arm turns exactly as the speaker's), over the frames whose pose the robot can show
  (`reachable`). An arm whose joints can turn the forearm about the upper arm (NAO's, Poppy's:
  `shows_forearm_turn`) is judged on the upper arm and forearm directions (a 6-vector); one that
  cannot (OP3's 3 joints: shoulder pitch and roll, elbow) on what its shoulder and elbow angles
  set, the upper arm's direction and the elbow's bend (the angle between upper arm and forearm,
  rad): its elbow bends in the plane of the shoulder's side axis, so the speaker's forearm turn
  about the upper arm is never its to show (with both directions, even the best configuration of
  each frame, found apart from the solver, correlates 0.87-0.89 with the speaker's on the frames
  within tolerance, which are the calm ones: their spread, 1-3 deg, is below the tolerance);
- `reachable`: frames where some joint configuration inside the robot's range shows those
  figures within `REACH_TOLERANCE_RAD` each, found on a grid of the chain's joint space, not by
  the solver (so a solver that misses a reachable pose is caught);
- `hand_correlation`: the hand's place, shoulder to wrist in the arm's length (the upper arm and
  forearm directions laid along an arm of the speaker's proportions, for the speaker and the robot
  alike), over every frame: what a viewer reads as "the same gesture" even where the segments
  cannot match;
- `at_limit`: per joint the share of frames within `AT_LIMIT_RAD` of a hard limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gesture_robot.retarget.retargeter import Retargeter

#: Both directions within this angle (rad) of the speaker's: the pose counts as shown.
REACH_TOLERANCE_RAD = 0.3
#: Grid points per joint of an arm when the reachable set is sampled (at most `GRID_POINTS_MAX` in all).
GRID_POINTS_MAX = 60_000
#: Finite-difference step (rad) and relative singular-value floor of `shows_forearm_turn`'s rank.
_RANK_STEP_RAD = 1e-4
_RANK_TOLERANCE = 1e-3
#: A joint this close (rad) to a hard limit is "at the limit" (issue 20's measure).
AT_LIMIT_RAD = 0.01
ARMS = (("left_arm", "left"), ("right_arm", "right"))


@dataclass(frozen=True)
class ArmQuality:
    segment_correlation: float
    reachable_share: float
    hand_correlation: float


def vector_correlation(human: np.ndarray, robot: np.ndarray) -> float:
    """Correlation of two (T, ...) series of vectors: each flattened per frame, mean removed."""
    h = human.reshape(human.shape[0], -1)
    r = robot.reshape(robot.shape[0], -1)
    h, r = h - h.mean(axis=0), r - r.mean(axis=0)
    return float((h * r).sum() / np.sqrt((h * h).sum() * (r * r).sum()))


def robot_segments(retargeter: Retargeter, angles: np.ndarray, chain: str) -> np.ndarray:
    """(T, 2, 3) the robot's upper arm and forearm unit directions for angles (T, n) in robot order."""
    import mujoco

    solver = retargeter.solver
    upper, fore = solver._directions[chain][:2]
    points = [p for d in (upper, fore) for p in (d.a, d.b) if p is not None]
    bodies = np.array([upper.frame_body] + [p.body_id for p in points], dtype=np.intp)
    offsets = np.array([p.offset for p in points])
    xpos = np.empty((angles.shape[0], bodies.size, 3))
    xmat = np.empty((angles.shape[0], bodies.size, 9))
    model, data = solver.model, solver.data
    for t, q in enumerate(angles):
        data.qpos[solver._qpos] = q
        mujoco.mj_kinematics(model, data)
        xpos[t], xmat[t] = data.xpos[bodies], data.xmat[bodies]
    rotations = xmat.reshape(angles.shape[0], bodies.size, 3, 3)
    world = xpos[:, 1:] + np.einsum("tpij,pj->tpi", rotations[:, 1:], offsets)
    segments = np.stack([world[:, 1] - world[:, 0], world[:, 3] - world[:, 2]], axis=1)
    local = np.einsum("tji,tkj->tki", rotations[:, 0], segments)
    return local / np.linalg.norm(local, axis=2, keepdims=True)


def shows_forearm_turn(retargeter: Retargeter, chain: str) -> bool:
    """Whether the chain's joints can turn the forearm about the upper arm: its segment directions'
    Jacobian has rank 4 (both unit directions' degrees of freedom) at generic configurations."""
    robot = retargeter.robot
    rows = [robot.index(name) for name in robot.chains[chain]]
    rng = np.random.default_rng(0)
    rank = 0
    for _ in range(3):
        q = robot.rest_pose.copy()
        q[rows] = rng.uniform(robot.pos_min[rows], robot.pos_max[rows])
        moved = np.tile(q, (len(rows) + 1, 1))
        moved[np.arange(1, len(rows) + 1), rows] += _RANK_STEP_RAD
        segments = robot_segments(retargeter, moved, chain).reshape(len(rows) + 1, 6)
        jacobian = (segments[1:] - segments[0]) / _RANK_STEP_RAD
        singular = np.linalg.svd(jacobian, compute_uv=False)
        rank = max(rank, int((singular > _RANK_TOLERANCE * singular.max()).sum()))
    return rank >= 4


def shown_figures(segments: np.ndarray, forearm_turn: bool) -> np.ndarray:
    """(T, 6) upper arm and forearm directions, or (T, 4) upper arm direction and elbow bend (rad),
    from directions (T, 2, 3): what an arm with (or without) a forearm turn is judged on."""
    if forearm_turn:
        return segments.reshape(segments.shape[0], 6)
    bend = np.arccos(np.clip((segments[:, 0] * segments[:, 1]).sum(axis=1), -1.0, 1.0))
    return np.concatenate([segments[:, 0], bend[:, None]], axis=1)


def human_segments(retargeter: Retargeter, positions: np.ndarray, side: str) -> np.ndarray:
    """(T, 2, 3) the speaker's upper arm and forearm unit directions (torso frame); NaN where undefined."""
    out = np.full((positions.shape[0], 2, 3), np.nan)
    for t, pose in enumerate(np.asarray(positions, dtype=np.float64)):
        read = retargeter.reader.read(pose)
        if read is None:
            continue
        arm = getattr(read, side)
        if arm.upper is not None and arm.fore is not None:
            out[t] = arm.upper, arm.fore
    return out


def human_upper_shares(retargeter: Retargeter, positions: np.ndarray, side: str) -> np.ndarray:
    """(T,) the speaker's upper arm's share of shoulder -> elbow -> wrist per frame (0.5 where undefined)."""
    out = np.full(positions.shape[0], 0.5)
    for t, pose in enumerate(np.asarray(positions, dtype=np.float64)):
        read = retargeter.reader.read(pose)
        share = getattr(read, side).upper_share if read is not None else None
        out[t] = share if share is not None else 0.5
    return out


def hand_place(segments: np.ndarray, upper_shares: np.ndarray) -> np.ndarray:
    """(T, 3) shoulder -> wrist in the arm's length: upper arm and forearm directions (T, 2, 3) laid
    along an arm of the speaker's proportions (`upper_shares` (T,)), so every robot is compared alike."""
    shares = np.asarray(upper_shares, dtype=np.float64).reshape(-1, 1)
    return shares * segments[:, 0] + (1.0 - shares) * segments[:, 1]


_GRIDS: dict[tuple[str, str], np.ndarray] = {}


def _grid_segments(retargeter: Retargeter, chain: str) -> np.ndarray:
    """(G, 2, 3) the arm's directions over a grid of its joint space inside the robot's range."""
    robot = retargeter.robot
    key = (f"{robot.model_path}:{robot.pos_min.tobytes().hex()}{robot.pos_max.tobytes().hex()}", chain)
    if key not in _GRIDS:
        _GRIDS[key] = _sample_grid(retargeter, chain)
    return _GRIDS[key]


def _sample_grid(retargeter: Retargeter, chain: str) -> np.ndarray:
    robot = retargeter.robot
    rows = [robot.index(name) for name in robot.chains[chain]]
    per_joint = max(2, int(GRID_POINTS_MAX ** (1.0 / len(rows))))
    axes = [np.linspace(robot.pos_min[r], robot.pos_max[r], per_joint) for r in rows]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(rows))
    angles = np.tile(robot.rest_pose, (grid.shape[0], 1))
    angles[:, rows] = grid
    return robot_segments(retargeter, angles, chain)


def reachable(retargeter: Retargeter, chain: str, human: np.ndarray) -> np.ndarray:
    """(T,) bool: some configuration in range shows the frame's figures (`shown_figures`) within tolerance."""
    grid = _grid_segments(retargeter, chain)
    turn = shows_forearm_turn(retargeter, chain)
    grid_bend = shown_figures(grid, False)[:, 3]
    cos_min = np.cos(REACH_TOLERANCE_RAD)
    out = np.zeros(human.shape[0], dtype=bool)
    for t, frame in enumerate(human):
        if not np.isfinite(frame).all():
            continue
        cosines = np.einsum("gki,ki->gk", grid, frame)
        if turn:
            out[t] = bool((cosines.min(axis=1) >= cos_min).any())
        else:
            bend = shown_figures(frame[None], False)[0, 3]
            out[t] = bool(((cosines[:, 0] >= cos_min) & (np.abs(grid_bend - bend) <= REACH_TOLERANCE_RAD)).any())
    return out


def arm_quality(retargeter: Retargeter, positions: np.ndarray, angles: np.ndarray, chain: str) -> ArmQuality:
    """The chain's figures for a motion (T, J, 3) and the robot angles (T, n) retargeted from it."""
    side = dict(ARMS)[chain]
    human = human_segments(retargeter, positions, side)
    robot = robot_segments(retargeter, angles, chain)
    defined = np.isfinite(human).all(axis=(1, 2))
    shown = reachable(retargeter, chain, human) & defined
    turn = shows_forearm_turn(retargeter, chain)
    segment = (
        vector_correlation(shown_figures(human[shown], turn), shown_figures(robot[shown], turn))
        if shown.sum() > 2
        else float("nan")
    )
    shares = human_upper_shares(retargeter, positions, side)[defined]
    hand = vector_correlation(hand_place(human[defined], shares), hand_place(robot[defined], shares))
    return ArmQuality(segment, float(shown.mean()), hand)


def at_limit_share(retargeter: Retargeter, angles: np.ndarray) -> np.ndarray:
    """(n,) per joint the share of frames within AT_LIMIT_RAD of a hard limit."""
    robot = retargeter.robot
    near = (angles - robot.pos_min < AT_LIMIT_RAD) | (robot.pos_max - angles < AT_LIMIT_RAD)
    return near.mean(axis=0)
