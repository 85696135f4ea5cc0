"""No jump after a reconnect or a power loss (Dynamixel and Feetech), checked where the servos
are: the control loop drives real buses (the vendors' SDKs on a pty) into the emulator while the
cable is pulled and plugged back, or the servos lose power and slump; every goal the servos
applied must be inside the joint, velocity, acceleration and jerk limits for the time since
the one before (tests/fault_helpers.py), and torque comes back on where each servo is."""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from bus_helpers import emulated_hardware, recording_loop, torqued_bus
from e2e_helpers import wait_for
from fault_helpers import received_limit_check

from gesture_robot.control import GestureController
from gesture_robot.description import RobotDescription, ServoModel, load_robot
from gesture_robot.robot import control_tables as ct
from gesture_robot.robot.servo_setup import PROFILE_HEADROOM
from gesture_robot.robot.ticks import TickMap
from gesture_robot.runtime.clocks import MonotonicClock
from gesture_robot.runtime.scheduler import DeadlineScheduler, raise_thread_priority
from gesture_robot.sim.emulator import ServoEmulator
from gesture_robot.sim.servo_backend import KinematicServoState

PERIOD_S = 0.01
#: In-process emulator on a shared machine (see test_control_loop_timing.IN_PROCESS_JITTER_S).
IN_PROCESS_JITTER_S = 0.0015
#: The fault starts this long into the homing move (still fast) and lasts this long; the issue's
#: cable pull is 5 s (tests/test_fault_injection.py runs that through the daemon), 0.5 s shows
#: the same here: after 3 periods without a command the servos count as standing still, and the
#: bus finds the port gone and tries again (servo_presence.RECONNECT_BACKOFF_S: after 0.05, 0.1,
#: 0.2 s, ...) in vain before it comes back.
FAULT_AT_S = 0.15
OUTAGE_S = 0.5


class LoopThread:
    """The control loop on the real clock in its own (real-time where allowed) thread."""

    def __init__(self, robot: RobotDescription, bus, start_rad: np.ndarray):
        clock = MonotonicClock()
        self.controller = GestureController(robot, PERIOD_S, start_rad, frame_fps=20.0)
        self.loop = recording_loop(robot, bus, self.controller, clock)
        self.stop = threading.Event()
        self.scheduler = DeadlineScheduler(clock, PERIOD_S)
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        raise_thread_priority()
        while not self.stop.is_set():
            self.loop.run_cycle(self.scheduler.wait_next().started_s)

    def wire_stamps(self) -> np.ndarray:
        """When the bus put each sync write on the wire (time.monotonic), from the loop's record:
        the emulator's arrival stamps are corrected with them (`fault_helpers.arrivals_from_sends`)."""
        rows = self.loop.recorder.rows()
        return rows["sent_t"][rows["sent"]] + self.loop.recorder.origin_s

    def __enter__(self) -> "LoopThread":
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(timeout=5)


@pytest.fixture(params=["nao_dynamixel", "nao_feetech", "op3", "poppy_torso"])
def rig(request, short_gil_slices, tmp_path) -> Iterator[tuple[RobotDescription, ServoEmulator, object]]:
    """Servos 0.8 rad from rest (the homing move is under way when the fault strikes), a bus on
    them with torque on where they are."""
    robot = load_robot(request.param)
    with emulated_hardware(robot, tmp_path) as emulator:
        tick_map = TickMap.from_robot(robot)
        away = np.clip(robot.rest_pose + 0.8, robot.pos_min + 0.05, robot.pos_max - 0.05)
        emulator.power_loss(dict(zip(tick_map.servo_ids, (int(t) for t in tick_map.angles_to_ticks(away)))))
        with torqued_bus(robot, emulator) as bus:
            yield robot, emulator, bus


def _present_rad(robot: RobotDescription, emulator: ServoEmulator) -> np.ndarray:
    tick_map = TickMap.from_robot(robot)
    ticks = emulator.present_ticks()
    return tick_map.ticks_to_angles(np.array([ticks[sid] for sid in tick_map.servo_ids]))


def _into_the_homing_move(emulator: ServoEmulator) -> None:
    """Returns `FAULT_AT_S` into the homing move, and not before every servo has received goals of
    it: on a loaded machine the loop's first goals can take longer than that to reach them all, and
    a servo without a segment before the fault leaves nothing of it to judge."""
    started_s = time.monotonic()
    every_servo_moving = wait_for(
        lambda: all(emulator.received_goals().of(sid)[0].size >= 2 for sid in emulator.servos), 10.0
    )
    assert every_servo_moving, "the homing move never reached every servo"
    time.sleep(max(0.0, FAULT_AT_S - (time.monotonic() - started_s)))


def _torque(emulator: ServoEmulator) -> list[int]:
    return [servo.get("torque_enable") for servo in emulator.servos.values()]


def test_a_pulled_and_replugged_cable_moves_on_from_where_the_servos_are(rig) -> None:
    robot, emulator, bus = rig
    with LoopThread(robot, bus, bus.read_positions()) as run:
        _into_the_homing_move(emulator)
        emulator.close_port()
        time.sleep(OUTAGE_S)
        emulator.reopen_port()
        assert wait_for(lambda: bus.stats.reconnects >= 1 and bus.connected, 10.0), "never reconnected"
        assert wait_for(lambda: np.abs(_present_rad(robot, emulator) - robot.rest_pose).max() < 0.02, 10.0)
    bus.read_positions()
    check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, sent_s=run.wire_stamps())
    assert check.ok, check.summary()
    assert all(_torque(emulator)) and run.loop.recorder.rows()["reseed"].shape[0] > 0
    assert bus.stats.reseeds >= len(robot.joints)


def test_servos_back_from_a_power_loss_are_treated_as_new_and_move_within_limits(rig) -> None:
    robot, emulator, bus = rig
    tick_map = TickMap.from_robot(robot)
    slumped = tick_map.angles_to_ticks(robot.pos_min)  # the slump: each to its minimum
    with LoopThread(robot, bus, bus.read_positions()) as run:
        _into_the_homing_move(emulator)
        emulator.faults.unpowered_ids.update(emulator.servos)  # no power: nobody hears or answers
        emulator.power_loss(dict(zip(tick_map.servo_ids, (int(t) for t in slumped))))
        time.sleep(OUTAGE_S)
        emulator.faults.unpowered_ids.clear()  # power is back: RAM at power-on values
        assert wait_for(lambda: all(_torque(emulator)), 10.0), _torque(emulator)
        assert wait_for(lambda: np.abs(_present_rad(robot, emulator) - robot.rest_pose).max() < 0.02, 15.0)
    bus.read_positions()
    check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, sent_s=run.wire_stamps())
    assert check.ok, check.summary()
    # A segment per servo before the loss and one after it: each started where the servo was.
    assert check.segments >= 2 * len(robot.joints)


def test_a_short_power_dip_is_found_by_the_torque_check_and_the_servo_treated_as_new(rig) -> None:
    """An X-series servo ignores goals while torque is off, so the bus finds it (torque off,
    power-on profile) before it moves. A Feetech STS goes to the next goal without torque ever
    being enabled, but every goal packet carries its speed and acceleration profile
    (`FeetechBus._goal_block`), so it moves there within the joint's limits."""
    robot, emulator, bus = rig
    tick_map = TickMap.from_robot(robot)
    with LoopThread(robot, bus, bus.read_positions()) as run:
        assert wait_for(lambda: np.abs(_present_rad(robot, emulator) - robot.rest_pose).max() < 0.02, 10.0)
        with ShaftPeaks(robot, emulator) as shaft:
            # The servos kept answering (a dip shorter than the bus notices): torque off, slumped.
            emulator.power_loss(
                dict(zip(tick_map.servo_ids, (int(t) for t in tick_map.angles_to_ticks(robot.pos_min))))
            )
            assert wait_for(lambda: all(_torque(emulator)), 10.0), _torque(emulator)
            assert wait_for(lambda: np.abs(_present_rad(robot, emulator) - robot.rest_pose).max() < 0.02, 15.0)
    bus.read_positions()
    check = received_limit_check(emulator, robot, arrival_jitter_s=IN_PROCESS_JITTER_S, sent_s=run.wire_stamps())
    assert check.ok, check.summary()
    # The move from the slump back to rest, as the shafts made it (the goal log cannot show it on
    # an STS: the goal that switched torque on is the first of its segment): within the servo
    # profile the bus sets, the joint limits times PROFILE_HEADROOM, plus one register unit (the
    # profile values are rounded up to a whole unit; the coarser family's unit: Dynamixel's).
    assert np.all(shaft.velocity_ratio <= PROFILE_HEADROOM + _DXL_VELOCITY_UNIT_RAD_S / robot.vel_max), (
        shaft.velocity_ratio
    )
    own_bound = np.array([_servo_bounds_its_acceleration(joint.servo_model) for joint in robot.joints])
    within = shaft.acceleration_ratio <= PROFILE_HEADROOM + _DXL_ACCELERATION_UNIT_RAD_S2 / robot.acc_max
    assert np.all(within | ~own_bound), shaft.acceleration_ratio


def _servo_bounds_its_acceleration(model: ServoModel) -> bool:
    """Every servo here bounds its shaft's acceleration with a register the bus writes and reads
    back before torque on (X: Profile Acceleration, STS: Acceleration, MX-28 on 1.0: Goal
    Acceleration) but the AX-12A, which has none (`ct.dynamixel_p1_profile`): its shaft follows
    each goal with the motor's own acceleration (the emulator's "no limit"), so the goals it
    received, judged above (`received_limit_check`), are its acceleration bound."""
    if model.protocol == "dynamixel" and model.protocol_version == 1.0:
        return "goal_acceleration" in ct.dynamixel_p1_profile(1.0, 1.0, model.name)
    return True


#: One Profile Velocity / Profile Acceleration unit of an X-series servo (control_tables), rad/s(^2).
_DXL_VELOCITY_UNIT_RAD_S = ct.DYNAMIXEL_VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0
_DXL_ACCELERATION_UNIT_RAD_S2 = ct.DYNAMIXEL_ACCELERATION_UNIT_RPM2 * 2.0 * math.pi / 3600.0


class ShaftPeaks:
    """Samples the emulator's shafts (its motion backend: the servo's own velocity and the
    acceleration its profile allows) every millisecond; keeps, per joint, the peak |velocity| /
    vel_max and, while it moves, the peak acceleration limit / acc_max."""

    def __init__(self, robot: RobotDescription, emulator: ServoEmulator):
        self.robot, self.emulator = robot, emulator
        self.tick_map = TickMap.from_robot(robot)
        self.velocity_ratio = np.zeros(len(robot.joints))
        self.acceleration_ratio = np.zeros(len(robot.joints))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.sample()
            time.sleep(0.001)

    def sample(self) -> None:
        """One sample of every shaft, velocity and acceleration limit from the same instant
        (`ServoEmulator.shaft_motion`)."""
        motion = self.emulator.shaft_motion()
        for index, sid in enumerate(self.tick_map.servo_ids):
            velocity, acceleration_limit = motion[sid]
            per_rad = float(self.tick_map.ticks_per_rad[index])
            speed = abs(velocity) / per_rad
            self.velocity_ratio[index] = max(self.velocity_ratio[index], speed / self.robot.vel_max[index])
            if speed > 0.0:
                self.acceleration_ratio[index] = max(
                    self.acceleration_ratio[index], acceleration_limit / per_rad / self.robot.acc_max[index]
                )

    def __enter__(self) -> "ShaftPeaks":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


class _PowerLossMidRead(KinematicServoState):
    """A shaft whose velocity, read by `reader`, is the last thing read before a power loss: the
    read starts one in another thread and gives it up to `POWER_LOSS_WAIT_S` to land."""

    POWER_LOSS_WAIT_S = 1.0

    def __init__(self, *args: object, **kwargs: object):
        self._velocity = 0.0
        self.reader: threading.Thread | None = None
        self.power_loss: Callable[[], None] | None = None
        self.loss_thread: threading.Thread | None = None
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    @property  # type: ignore[override]
    def velocity_ticks_s(self) -> float:
        velocity = self._velocity
        if self.power_loss is not None and threading.current_thread() is self.reader:
            self.loss_thread = threading.Thread(target=self.power_loss, daemon=True)
            self.power_loss = None
            self.loss_thread.start()
            self.loss_thread.join(self.POWER_LOSS_WAIT_S)
        return velocity

    @velocity_ticks_s.setter
    def velocity_ticks_s(self, value: float) -> None:
        self._velocity = value


def test_a_power_loss_while_the_shafts_are_sampled_is_no_unprofiled_motion() -> None:
    """The servo moves at its profile when the power dips; a sample may not pair its velocity
    from before the dip with the cleared profile ("no limit") from after it: that motion never
    happened (the shaft stops with its torque). The shafts' own time stands still here."""
    robot = load_robot("nao_feetech")
    emulator = ServoEmulator(robot)
    emulator.backend.advance = lambda dt_s: None
    tick_map = TickMap.from_robot(robot)
    sid = tick_map.servo_ids[0]
    state = emulator.backend.servos[sid]
    profile = dict(
        ct.feetech_profile(
            float(robot.vel_max[0]) * PROFILE_HEADROOM,
            float(robot.acc_max[0]) * PROFILE_HEADROOM,
            robot.joints[0].ticks_per_rev,
            True,
        )
    )
    emulator.backend.set_torque(sid, True)
    emulator.backend.set_profile(
        sid,
        profile["goal_speed"] * ct.FEETECH_STS_SPEED_UNIT_STEPS_S,
        profile["acceleration"] * ct.FEETECH_STS_ACCELERATION_UNIT_STEPS_S2,
    )
    moving = _PowerLossMidRead(**dataclasses.asdict(state))
    moving.velocity_ticks_s = -0.8 * float(tick_map.ticks_per_rad[0])  # 0.8 rad/s, homing's end
    emulator.backend.servos[sid] = moving
    slumped = int(tick_map.angles_to_ticks(robot.pos_min)[0])
    moving.reader, moving.power_loss = threading.current_thread(), lambda: emulator.power_loss({sid: slumped})
    shaft = ShaftPeaks(robot, emulator)
    shaft.sample()
    assert moving.loss_thread is not None
    moving.loss_thread.join(5)
    shaft.sample()
    assert not moving.torque_enabled and moving.velocity_ticks_s == 0.0  # the dip did land
    assert shaft.acceleration_ratio[0] <= PROFILE_HEADROOM + _DXL_ACCELERATION_UNIT_RAD_S2 / robot.acc_max[0], (
        shaft.acceleration_ratio
    )
