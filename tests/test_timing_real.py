"""One real run of more than 30 s: the daemon live on MuJoCo while the model runs.

What is checked is what must hold on any machine, loaded or not: every cycle is accounted for
(run or counted as missed), the record agrees with the statistics, no command breaks a limit and
the run ends at rest. How small the jitter and the misses were is a speed figure: `gesture-robot
bench` (area runtime) measures it against its goals; a unit test on a shared machine does not.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_daemon import assert_limits_held, model_path  # noqa: F401  (session fixture)

from gesture_robot.bench.runtime import speech_with_pauses
from gesture_robot.config import load_config
from gesture_robot.runtime.daemon import Daemon
from gesture_robot.runtime.daemon_options import DaemonOptions

RUN_SECONDS = 31.0


@pytest.fixture(scope="module")
def live_run(model_path, tmp_path_factory):  # noqa: F811
    folder = tmp_path_factory.mktemp("timing")
    wav = speech_with_pauses(RUN_SECONDS + 5.0, folder / "speech.wav")
    record = folder / "run.npz"
    # The cycles stay on the fixed grid k * period (no alignment to the poses' arrivals, which moves
    # the grid now and then): the record's start times are then checked against that grid.
    config = load_config(
        overrides={
            "audio.source": str(wav),
            "model.path": str(model_path),
            "api.port": 0,
            "control.align_to_poses": False,
        }
    )
    daemon = Daemon(DaemonOptions(config=config, sim=True, duration_s=RUN_SECONDS, record_path=record, viewer=False))
    status = daemon.run()
    with np.load(record) as data:
        return daemon, status, {k: data[k] for k in data.files}


@pytest.mark.slow
def test_a_30_second_live_run_accounts_for_every_cycle(live_run):
    daemon, status, record = live_run
    assert status == 0
    snap = daemon.stats.snapshot()
    total = snap.cycles + snap.missed_deadlines
    assert total * float(record["control_period_s"]) >= 30.0
    assert 0.0 <= snap.miss_fraction < 1.0 and snap.jitter_p50_ms <= snap.jitter_p99_ms <= snap.jitter_max_ms


@pytest.mark.slow
def test_the_recorded_start_times_agree_with_the_loop_statistics(live_run):
    daemon, _, record = live_run
    period = float(record["control_period_s"])
    t = record["t"]
    # Cycle k starts at k * period (t counts from cycle 0's start) plus its lateness, which is
    # below half a period unless the loop overran (then it counts as missed, checked below).
    index = np.round(t / period).astype(int)
    lateness_ms = (t - index * period) * 1e3
    snap = daemon.stats.snapshot()
    # The record's time axis starts at cycle 0's (slightly late) start, the statistics' at its
    # deadline: the two differ by that constant, so compare spreads above the median.
    spread_record = np.percentile(lateness_ms, 99) - np.percentile(lateness_ms, 50)
    spread_stats = snap.jitter_p99_ms - snap.jitter_p50_ms
    assert spread_record == pytest.approx(spread_stats, abs=0.02)
    assert lateness_ms.max() - np.percentile(lateness_ms, 50) <= snap.jitter_max_ms + 0.02
    assert int(np.sum(np.diff(index) - 1)) == snap.missed_deadlines


@pytest.mark.slow
def test_the_live_run_holds_every_limit_and_ends_at_rest(live_run):
    daemon, _, record = live_run
    assert_limits_held(record)
    assert np.abs(record["commanded"][-1] - daemon.robot.rest_pose).max() < 0.01
    assert record["speaking"].any() and not record["speaking"].all()
