"""Motion features (positions + velocities) and their statistics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gesture_robot.errors import CheckpointError
from gesture_robot.motion.features import MotionNormalizer, motion_features, positions_from_features


def test_64_joints_give_384_dims_positions_then_velocities() -> None:
    times_s = np.arange(40) / 20.0
    positions = np.zeros((40, 64, 3))
    positions[:, 5, 1] = 3.0 * times_s  # joint 5 rises at 3 units per second
    features = motion_features(positions, fps=20.0)
    assert features.shape == (40, 384)
    np.testing.assert_array_equal(features[:, :192].reshape(40, 64, 3), positions)
    np.testing.assert_allclose(features[:, 192 + 5 * 3 + 1], 3.0, atol=1e-12)
    assert np.abs(np.delete(features[:, 192:], 5 * 3 + 1, axis=1)).max() == 0.0
    np.testing.assert_array_equal(positions_from_features(features, 64), positions)


def test_velocity_of_a_sine_is_its_derivative_in_units_per_second() -> None:
    times_s = np.arange(200) / 20.0
    positions = np.sin(2 * np.pi * 0.5 * times_s).reshape(200, 1, 1) * np.ones((1, 1, 3))
    velocity = motion_features(positions, 20.0)[:, 3]
    truth = 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * times_s)
    # Central differences at 20 fps scale a 0.5 Hz sine's slope by sin(w h) / (w h) = 0.9959.
    assert np.abs(velocity[1:-1] - truth[1:-1]).max() < 0.005 * np.pi


def test_normalizer_gives_mean_zero_and_max_abs_one_per_dim() -> None:
    rng = np.random.default_rng(1)
    takes = [rng.normal(5.0, 3.0, (100, 6)), rng.normal(-1.0, 0.5, (37, 6))]
    takes[0][:, 2] = 4.0  # a dimension that never moves
    normalizer = MotionNormalizer.fit(takes)
    stacked = normalizer.normalize(np.concatenate(takes))
    np.testing.assert_allclose(stacked.mean(axis=0), 0.0, atol=1e-12)
    moving = [0, 1, 3, 4, 5]
    np.testing.assert_allclose(np.abs(stacked[:, moving]).max(axis=0), 1.0, atol=1e-12)
    assert np.isfinite(stacked).all()


def test_denormalize_inverts_normalize_and_keeps_float32() -> None:
    data = np.random.default_rng(2).normal(size=(50, 12)).astype(np.float32)
    normalizer = MotionNormalizer.fit([data])
    normalized = normalizer.normalize(data)
    assert normalized.dtype == np.float32
    np.testing.assert_allclose(normalizer.denormalize(normalized), data, atol=1e-5)


def test_statistics_survive_json_round_trip() -> None:
    normalizer = MotionNormalizer.fit([np.random.default_rng(3).normal(size=(20, 9))])
    restored = MotionNormalizer.from_dict(json.loads(json.dumps(normalizer.to_dict())))
    np.testing.assert_array_equal(restored.mean, normalizer.mean)
    np.testing.assert_array_equal(restored.max_abs, normalizer.max_abs)


@pytest.mark.parametrize("data, words", [
    ({"mean": [0.0]}, "missing"),
    ({"mean": [0.0, 1.0], "max_abs": [1.0]}, "shapes"),
    ({"mean": [0.0], "max_abs": [0.0]}, "non-positive"),
    ({"format": 99, "mean": [0.0], "max_abs": [1.0]}, "newer"),
])
def test_corrupt_statistics_are_refused_clearly(data: dict, words: str) -> None:
    with pytest.raises(CheckpointError, match=words):
        MotionNormalizer.from_dict(data)


def test_fit_refuses_no_frames_and_mixed_dims() -> None:
    with pytest.raises(ValueError, match="no frames"):
        MotionNormalizer.fit([])
    with pytest.raises(ValueError, match="same D"):
        MotionNormalizer.fit([np.zeros((3, 4)), np.zeros((3, 5))])
