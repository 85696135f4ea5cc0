"""Resampling to 20 fps by interpolation, checked against analytic motion."""

from __future__ import annotations

import numpy as np
import pytest

from gesture_robot.motion.resample import resample_positions, resampled_frame_count


def _analytic(times_s: np.ndarray) -> np.ndarray:
    """(N, 2, 3): a 1.3 Hz sine, a 0.4 Hz cosine and a ramp on two joints (gesture-like rates)."""
    one = np.stack([10 * np.sin(2 * np.pi * 1.3 * times_s), 5 * np.cos(2 * np.pi * 0.4 * times_s), 3 * times_s], -1)
    return np.stack([one, -2 * one], axis=1)


@pytest.mark.parametrize("source_fps", [24, 25, 30, 60, 100, 120, 47.3])
def test_resampled_motion_matches_the_analytic_motion_at_20_fps(source_fps: float) -> None:
    n_source = int(6 * source_fps) + 1
    source = _analytic(np.arange(n_source) / source_fps)
    result = resample_positions(source, source_fps, 20.0)
    expected_frames = int(np.floor((n_source - 1) / source_fps * 20 + 1e-9)) + 1
    assert result.shape == (expected_frames, 2, 3)
    truth = _analytic(np.arange(expected_frames) / 20.0)
    # A cubic spline through 24+ fps samples of a 1.3 Hz sine of amplitude 10 is good to ~1e-3.
    assert np.abs(result - truth).max() < 5e-3


def test_frames_are_interpolated_not_dropped_between_incommensurate_rates() -> None:
    # 24 -> 20 fps: output frame 1 (t = 0.05 s) lies between source frames 1 and 2 (0.0417, 0.0833).
    source = np.arange(25, dtype=float).reshape(25, 1, 1) / 24.0  # position equals time: linear motion
    result = resample_positions(source, 24.0, 20.0, method="linear")
    np.testing.assert_allclose(result[:, 0, 0], np.arange(len(result)) / 20.0, atol=1e-12)
    assert result[1, 0, 0] == pytest.approx(0.05)
    assert np.abs(source[:, 0, 0] - 0.05).min() > 0.008  # no source frame holds that value


def test_linear_interpolation_never_overshoots_a_step() -> None:
    step = np.r_[np.zeros(30), np.ones(30)].reshape(60, 1, 1)
    result = resample_positions(step, 60.0, 20.0, method="linear")
    assert result.min() >= 0.0 and result.max() <= 1.0


def test_same_rate_is_a_copy_and_counts_cover_the_source_span() -> None:
    source = np.random.default_rng(0).normal(size=(11, 4, 3))
    np.testing.assert_array_equal(resample_positions(source, 20.0, 20.0), source)
    assert resampled_frame_count(121, 60.0, 20.0) == 41  # exactly 2 s -> 41 frames, the last at 2.0 s
    assert resampled_frame_count(1, 120.0, 20.0) == 1


def test_upsampling_from_a_low_rate_works_too() -> None:
    source = _analytic(np.arange(0, 61) / 10.0)
    result = resample_positions(source, 10.0, 20.0)
    assert result.shape[0] == 121
    np.testing.assert_allclose(result[::2], source, atol=1e-9)


@pytest.mark.parametrize("bad", [0.0, -20.0, float("nan")])
def test_non_positive_rates_are_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="frame rates must be positive"):
        resample_positions(np.zeros((5, 1, 3)), bad, 20.0)
