"""Training's progress bar counts frames (frames/s and time left), whatever the batch layout."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from gesture_robot.model.chunked import ChunkedSpeechEncoder
from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig
from gesture_robot.model.train_data import ChunkSource, WindowSource
from gesture_robot.model.train_loop import StageSettings, setup_distributed, train_one_epoch


def _mse(network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
    inputs, targets = batch
    return nn.functional.mse_loss(network(inputs), targets)


def test_progress_bar_shows_frames_per_second_and_time_left_for_chunks(capsys: pytest.CaptureFixture[str]) -> None:
    features = [np.random.default_rng(0).normal(size=(80, 4)).astype(np.float32)]
    windows = WindowSource(features, torch.randn(80, 3), 2, 2, np.zeros(4, dtype=np.float32))
    source = ChunkSource(windows, chunk_frames=10)
    encoder = SpeechEncoder(SpeechEncoderConfig(n_features=4, frame_widths=(8,), gru_units=4, output_size=3))
    network = ChunkedSpeechEncoder(encoder, 5)
    optimizer = torch.optim.Adam(network.parameters(), lr=1e-3)
    train_one_epoch(
        network,
        optimizer,
        _mse,
        source,
        StageSettings("speech", epochs=1, batch_size=2),
        1,
        setup_distributed("cpu"),
        progress=True,
    )
    bar = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    assert "speech epoch 1" in bar
    assert "80.0/80.0" in bar  # 8 chunks x 10 frames, counted in frames
    assert "frame/s" in bar and "<" in bar  # rate and elapsed<remaining
