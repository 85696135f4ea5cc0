"""Control cycles aligned with pose arrivals (runtime/alignment.py): the grid moves to just after
the arrivals' cluster, a little per cycle, and stays where arrivals are spread out."""

from __future__ import annotations

import numpy as np

from gesture_robot.runtime.alignment import MARGIN_S, CycleAligner, cycle_shift_s
from gesture_robot.runtime.clocks import VirtualClock
from gesture_robot.runtime.scheduler import DeadlineScheduler

PERIOD_S = 0.01


def _cluster(center_s: float, spread_s: float, n: int = 200, seed: int = 0) -> np.ndarray:
    return np.mod(center_s + np.random.default_rng(seed).uniform(-spread_s / 2, spread_s / 2, n), PERIOD_S)


def test_the_grid_moves_to_just_after_the_cluster_the_short_way_round():
    later = cycle_shift_s(_cluster(0.002, 0.001), PERIOD_S)  # arrivals 1.5..2.5 ms after a cycle
    assert 0.0025 < later <= 0.0025 + MARGIN_S + 1e-9
    earlier = cycle_shift_s(_cluster(0.007, 0.001), PERIOD_S)  # 6.5..7.5 ms: 2.5 ms before the next
    assert -0.0025 < earlier <= -0.0025 + MARGIN_S + 1e-9


def test_a_cluster_across_the_cycle_start_is_one_cluster():
    shift = cycle_shift_s(_cluster(0.0, 0.001), PERIOD_S)  # 9.5..10 and 0..0.5 ms
    assert 0.0004 < shift <= 0.0005 + MARGIN_S + 1e-9


def test_arrivals_spread_over_the_period_move_nothing():
    assert cycle_shift_s(np.random.default_rng(1).uniform(0, PERIOD_S, 200), PERIOD_S) == 0.0
    assert cycle_shift_s(np.array([]), PERIOD_S) == 0.0


def test_after_the_move_every_arrival_waits_at_most_the_margin_and_the_grid_holds():
    aligner = CycleAligner(PERIOD_S, window_poses=50, first_window_poses=50)
    arrivals = _cluster(0.0061, 0.0008, n=50)
    for phase in arrivals:
        aligner.arrived(100.0 + phase, 100.0)
    shift = aligner.shift_s()
    waits = np.mod(shift - arrivals, PERIOD_S)  # from each arrival to the next cycle on the moved grid
    assert np.mean(waits <= 0.0008 + MARGIN_S + 1e-6) >= 0.98  # the cluster's width and the margin at most
    for phase in arrivals:  # measured on the moved grid: nothing more to move
        aligner.arrived(100.0 + phase, 100.0 + shift)
    assert aligner.shift_s() == 0.0 and aligner.shifts == 1


def test_fewer_than_one_pose_in_a_hundred_misses_its_cycle_so_the_p99_wait_is_not_a_period():
    """A pose that arrives after its cycle started waits a whole period, so the wait's p99 is under
    a period only while under 1 % miss. Arrivals: 97.5 % within 0.8 ms around 2 ms, a tail of 2.5 %
    spread to 4 ms (a descheduled model process). The grid moves past 99.5 % of them: 0.5 % miss."""
    main = _cluster(0.002, 0.0008, n=975)
    tail = np.linspace(0.0025, 0.004, 25)
    arrivals = np.concatenate([main, tail])
    waits = np.mod(cycle_shift_s(arrivals, PERIOD_S) - arrivals, PERIOD_S)
    missed = waits > PERIOD_S / 2  # the cycle started just before it: it waits for the next one
    assert np.mean(missed) < 0.01
    assert np.percentile(waits, 99) < 0.003  # the tail's width and the margin, not a period


def test_the_scheduler_moves_its_grid_a_tenth_of_a_period_per_cycle():
    clock = VirtualClock(10.0)
    scheduler = DeadlineScheduler(clock, PERIOD_S, start_s=10.0)
    first = scheduler.wait_next().deadline_s
    scheduler.shift(-0.0035)
    assert scheduler.shifting
    deadlines = [first] + [scheduler.wait_next().deadline_s for _ in range(8)]
    gaps = np.diff(deadlines)
    assert np.allclose(gaps[:3], 0.009) and np.isclose(gaps[3], 0.0095) and np.allclose(gaps[4:], PERIOD_S)
    assert not scheduler.shifting
    assert np.isclose(deadlines[-1], first + 8 * PERIOD_S - 0.0035)
