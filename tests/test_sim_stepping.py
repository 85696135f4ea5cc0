"""One stepping rule at every control rate: simulated time keeps pace with the control periods.

`SimWorld.step(period)` takes the whole physics steps due and carries the remainder, so n cycles
of any period advance n x period of simulated time within one physics step (rounding a 5 ms cycle
to 2 steps of 2 ms ran 200 Hz 20 % slow), for the MuJoCo bus (`--sim`, `render`) and the emulator's
MuJoCo backend (`emulate --sim`, stepped by the wall time between packets) alike. Counted in steps
and simulated seconds against the cycles and arrival times handed in, no clocks read.
"""

from __future__ import annotations

import numpy as np
import pytest

from gesture_robot.description import load_robot
from gesture_robot.sim.mujoco_bus import MujocoBus
from gesture_robot.sim.world import SimWorld

SIMULATED_S = 3.0


@pytest.fixture(scope="module")
def world() -> SimWorld:
    return SimWorld(load_robot("nao_sim"))


@pytest.mark.parametrize("rate_hz", [100.0, 200.0, 333.0])
def test_simulated_time_keeps_pace_with_the_control_cycles(world: SimWorld, rate_hz: float) -> None:
    world.reset()
    period_s = 1.0 / rate_hz
    cycles = int(SIMULATED_S * rate_hz)
    steps = [world.step(period_s) for _ in range(cycles)]
    assert abs(world.time_s - cycles * period_s) < world.timestep_s
    assert sum(steps) == int(cycles * period_s / world.timestep_s + 1e-9)
    assert max(steps) - min(steps) <= 1  # spread evenly: 2, 3, 2, 3, ... at 200 Hz


@pytest.mark.parametrize("rate_hz", [100, 200, 333])
def test_the_mujoco_bus_advances_one_simulated_second_per_second_of_writes(world: SimWorld, rate_hz: int) -> None:
    """`--sim` and `render`: one write per control cycle, each a period of simulated time."""
    world.reset()
    bus = MujocoBus(world.robot, world, control_period_s=1.0 / rate_hz)
    bus.open()
    for _ in range(rate_hz):
        assert bus.write_goals(world.robot.rest_pose)
    assert world.time_s == pytest.approx(1.0, abs=world.timestep_s)


@pytest.mark.parametrize("rate_hz", [100.0, 200.0, 333.0])
def test_the_emulators_physics_keeps_the_wall_time_between_packets(world: SimWorld, rate_hz: float) -> None:
    """`emulate --sim`: the emulator steps its MuJoCo backend by the wall time between packets (here
    handed to `receive` as arrival times: a virtual wall clock), so simulated time keeps the host's."""
    from gesture_robot.sim import dxl_wire
    from gesture_robot.sim.emulator import ServoEmulator
    from gesture_robot.sim.mujoco_backend import MujocoServoBackend

    world.reset()
    servos = load_robot("nao_dynamixel")
    emulator = ServoEmulator(servos, backend=MujocoServoBackend(world, servos), wire_timing=False)
    ping = dxl_wire.build_packet(1, 0x01, b"")
    period_s, packets = 1.0 / rate_hz, int(SIMULATED_S * rate_hz)
    emulator.receive(ping, 100.0, client_bps=servos.bus.baud)  # the clock's start
    started_s = world.time_s
    for k in range(1, packets + 1):
        emulator.receive(ping, 100.0 + k * period_s)
    assert emulator.stats.packets == packets + 1
    assert abs(world.time_s - started_s - packets * period_s) < world.timestep_s


def test_a_step_shorter_than_the_physics_step_is_carried_not_rounded_up(world: SimWorld) -> None:
    world.reset()
    assert [world.step(0.0005) for _ in range(8)] == [0, 0, 0, 1, 0, 0, 0, 1]
    assert world.time_s == pytest.approx(0.004)
    assert np.isfinite(world.joint_positions()).all()
