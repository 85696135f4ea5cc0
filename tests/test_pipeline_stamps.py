"""GesturePipeline: each pose carries the capture time of the newest audio it could have been
computed from, however the audio was chunked (a late chunk must not hide latency)."""

from __future__ import annotations

import numpy as np
import pytest

from gesture_robot.model import load_model
from gesture_robot.runtime.model_child import _next_read
from gesture_robot.runtime.pipeline import GesturePipeline

RATE = 16000


def _speechlike(seconds: float) -> np.ndarray:
    t = np.arange(int(seconds * RATE)) / RATE
    return (0.3 * np.sin(2 * np.pi * 150 * t) * (0.5 + 0.5 * np.sin(2 * np.pi * 3 * t))).astype(np.float32)


def test_a_chunk_of_many_blocks_stamps_each_pose_as_its_own_blocks_would():
    model = load_model()
    samples = _speechlike(3.0)
    block = RATE // 100
    by_block = GesturePipeline(model, RATE)
    block_stamps = {}
    for begin in range(0, samples.size, block):
        for pose in by_block.push(samples[begin : begin + block], (begin + block) / RATE):
            block_stamps[pose.frame_index] = pose.newest_audio_s
    whole = GesturePipeline(model, RATE).push(samples, samples.size / RATE)
    assert len(whole) == len(block_stamps) > 30
    stamps = np.array([pose.newest_audio_s for pose in whole])
    assert np.allclose(stamps, [block_stamps[pose.frame_index] for pose in whole], atol=1e-9)
    assert np.allclose(np.diff(stamps), 1.0 / model.fps)  # one model frame of audio apart


@pytest.mark.parametrize(("rate", "block"), [(16000, 160), (16000, 441), (44100, 441), (48000, 512), (22050, 1024)])
def test_reading_ahead_of_the_next_pose_delays_no_pose(rate, block):
    """The live model stage reads as `model_child._next_read` says (the blocks before the one that
    can complete the next pose together, then that one): fed that way, every pose comes out with
    the same block as fed block by block, and the same pose, with fewer reads; with blocks of
    the stamp's 10 ms, each pose from a read of its last block alone, as before."""
    model = load_model()
    t = np.arange(int(4.0 * rate)) / rate
    samples = (0.3 * np.sin(2 * np.pi * 150 * t) * (0.5 + 0.5 * np.sin(2 * np.pi * 3 * t))).astype(np.float32)
    each, ahead = GesturePipeline(model, rate), GesturePipeline(model, rate)
    by_block, by_read, pending, reads, last_read_sizes = [], [], [], 0, set()
    for k, begin in enumerate(range(0, samples.size, block)):
        piece = samples[begin : begin + block]
        by_block += [(k, pose.positions) for pose in each.push(piece, 0.0)]
        pending.append(piece)
        if sum(p.size for p in pending) >= _next_read(ahead, requests=False)[1]:
            poses = ahead.push(np.concatenate(pending), 0.0)
            by_read += [(k, pose.positions) for pose in poses]
            if poses:
                last_read_sizes.add(len(pending))
            pending, reads = [], reads + 1
    assert len(by_read) == len(by_block) > 40
    assert [k for k, _ in by_read] == [k for k, _ in by_block]
    np.testing.assert_allclose([p for _, p in by_read], [p for _, p in by_block], atol=1e-5)
    assert reads <= k + 1
    if block * model.fps * 2 <= rate:  # two or more blocks per pose: fewer reads than blocks
        assert reads < k + 1
    if block == ahead.stamp_samples:
        assert last_read_sizes == {1} and reads < 0.5 * (k + 1)
    assert _next_read(ahead, requests=True) == (0.02, 1)  # a request waits no longer than before
