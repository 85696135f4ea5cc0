"""PosePlayout: poses played at the model's rate on the control clock, as late as bursts need
and no later."""

from __future__ import annotations

import numpy as np

from gesture_robot.runtime.pipeline import PoseFrame
from gesture_robot.runtime.playout import PosePlayout

PERIOD_S = 0.01     # 100 Hz control cycles
FPS = 20.0


def _pose(index: int) -> PoseFrame:
    return PoseFrame(np.zeros((1, 3), np.float32), index, 0.0, True)


def _cycle_times(n: int, seed: int = 0) -> np.ndarray:
    """Control cycle start times: on a 10 ms grid, each a few microseconds late (real start jitter)."""
    return 100.0 + np.arange(n) * PERIOD_S + np.random.default_rng(seed).uniform(0.0, 50e-6, n)


def test_steady_poses_are_handed_over_in_the_cycle_they_arrive():
    playout = PosePlayout(FPS)
    times = _cycle_times(2000)
    waits = []
    for cycle, now in enumerate(times):
        if cycle % 5 == 0:                      # one pose every 50 ms, taken at a control cycle
            playout.arrive(_pose(cycle // 5), now)
            arrived = now
        waits += [now - arrived for _ in playout.due(now)]
    assert len(waits) == 400
    assert max(waits) == 0.0                    # never held back a cycle (10 ms) by rounding or jitter


def test_a_burst_is_played_one_frame_apart_and_the_buffer_shrinks_back_when_arrivals_are_steady():
    playout = PosePlayout(FPS, shrink_window_s=1.0)
    times = _cycle_times(1000)
    arrived: dict[int, float] = {}
    handed: dict[int, float] = {}
    for cycle, now in enumerate(times):
        if cycle < 100 and cycle % 25 == 0:     # for 1 s: bursts of 5 poses every 250 ms
            new = range(cycle // 5, cycle // 5 + 5)
        elif cycle >= 100 and cycle % 5 == 0:   # then one pose every 50 ms
            new = range(cycle // 5 + 4, cycle // 5 + 5)
        else:
            new = range(0)
        for k in new:
            playout.arrive(_pose(k), now)
            arrived[k] = now
        handed.update({pose.frame_index: now for pose in playout.due(now)})
    gaps = np.diff([handed[k] for k in range(20)])
    assert np.allclose(gaps, 1.0 / FPS, atol=1e-4)          # the bursts play out at 20 fps
    steady = [k for k in arrived if arrived[k] > times[800]]
    assert steady and all(handed[k] == arrived[k] for k in steady)   # no buffer left once steady
    assert playout.delay_s == 0.0
