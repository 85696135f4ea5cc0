"""The generic training loop: it learns, stops early, keeps the best weights and resumes exactly."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from torch import nn

from gesture_robot.errors import CheckpointError
from gesture_robot.model.train_loop import (
    StageSettings,
    TensorSource,
    TrainingState,
    fit,
    load_state,
    save_state,
    setup_distributed,
    state_path_for,
)


def _regression_data(n: int, seed: int) -> TensorSource:
    generator = torch.Generator().manual_seed(seed)
    inputs = torch.randn(n, 4, generator=generator)
    targets = inputs @ torch.tensor([[1.0], [-2.0], [0.5], [3.0]]) + 0.01 * torch.randn(n, 1, generator=generator)
    return TensorSource(inputs, targets)


def _network() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(4, 16), nn.Tanh(), nn.Dropout(0.1), nn.Linear(16, 1))


def _mse(network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
    inputs, targets = batch
    return nn.functional.mse_loss(network(inputs), targets)


def _fit_toy_from_scratch(settings: StageSettings, state_path: Path, resume: bool = False) -> TrainingState:
    """A fresh toy network fitted on 128 training and 32 validation rows, its state at `state_path`."""
    train, val = _regression_data(128, 0), _regression_data(32, 1)
    return fit(_network(), _mse, train, val, settings, setup_distributed("cpu"), state_path=state_path, resume=resume)


def test_fit_learns_a_regression_and_records_every_epoch(tmp_path: Path) -> None:
    network = _network()
    settings = StageSettings("toy", epochs=15, batch_size=32, learning_rate=1e-2, seed=1)
    state = fit(
        network,
        _mse,
        _regression_data(512, 0),
        _regression_data(128, 1),
        settings,
        setup_distributed("cpu"),
        state_path=tmp_path / "toy.state",
    )
    assert [r.epoch for r in state.history] == list(range(1, 16))
    assert state.history[0].val_loss > 1.0  # the targets have variance ~14.25
    assert state.best_val_loss < 0.1 * state.history[0].val_loss
    assert load_state(tmp_path / "toy.state").finished


def test_best_weights_are_loaded_at_the_end(tmp_path: Path) -> None:
    network = _network()
    settings = StageSettings("toy", epochs=6, batch_size=64, learning_rate=5e-2, seed=2)
    val = _regression_data(128, 1)
    state = fit(network, _mse, _regression_data(256, 0), val, settings, setup_distributed("cpu"))
    network.eval()
    with torch.no_grad():
        loss_now = float(_mse(network, val.tensors, False))
    assert loss_now == pytest.approx(state.best_val_loss, rel=1e-5)
    assert state.best_val_loss == min(r.val_loss for r in state.history)


def test_training_stops_early_when_validation_loss_does_not_improve() -> None:
    settings = StageSettings("frozen", epochs=50, batch_size=64, learning_rate=0.0, patience=3)
    state = fit(_network(), _mse, _regression_data(128, 0), _regression_data(64, 1), settings, setup_distributed("cpu"))
    # Learning rate 0: epoch 1 sets the best, epochs 2..4 do not beat it, so it stops after epoch 4.
    assert state.epochs_done == 4 and state.best_epoch == 1 and state.finished


class _KillAt:
    """A loss that raises (as a kill would stop the process) on the n-th training batch."""

    def __init__(self, batch_number: int):
        self.remaining = batch_number

    def __call__(self, network: nn.Module, batch: tuple[torch.Tensor, ...], training: bool) -> torch.Tensor:
        if training:
            self.remaining -= 1
            if self.remaining == 0:
                raise KeyboardInterrupt("killed mid-epoch")
        return _mse(network, batch, training)


def test_resume_after_an_interruption_gives_the_same_weights_as_an_uninterrupted_run(tmp_path: Path) -> None:
    settings = StageSettings("toy", epochs=5, batch_size=32, learning_rate=1e-2, seed=3)
    train, val = _regression_data(256, 0), _regression_data(64, 1)
    context = setup_distributed("cpu")
    straight = _network()
    fit(straight, _mse, train, val, settings, context)

    state_path = tmp_path / "toy.state"
    with pytest.raises(KeyboardInterrupt):
        fit(_network(), _KillAt(8 * 2 + 3), train, val, settings, context, state_path=state_path)  # in epoch 3
    assert load_state(state_path).epochs_done == 2  # only the epoch in progress was lost
    resumed = _network()
    state = fit(resumed, _mse, train, val, settings, context, state_path=state_path, resume=True)
    assert [r.epoch for r in state.history] == [1, 2, 3, 4, 5]
    for a, b in zip(straight.state_dict().values(), resumed.state_dict().values()):
        assert torch.equal(a, b)


def test_a_corrupt_state_file_is_refused_clearly(tmp_path: Path) -> None:
    settings = StageSettings("toy", epochs=2, batch_size=64)
    state_path = tmp_path / "toy.state"
    _fit_toy_from_scratch(settings, state_path)
    data = state_path.read_bytes()
    state_path.write_bytes(data[: len(data) // 2])  # truncated, as a full disk would leave it
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        _fit_toy_from_scratch(settings, state_path, resume=True)
    state_path.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="delete .* and train again without --resume"):
        load_state(state_path)


def test_resuming_with_other_settings_is_refused(tmp_path: Path) -> None:
    state_path = tmp_path / "toy.state"
    _fit_toy_from_scratch(StageSettings("toy", epochs=1, batch_size=64), state_path)
    with pytest.raises(CheckpointError, match="batch_size: saved 64, now 32"):
        _fit_toy_from_scratch(StageSettings("toy", epochs=1, batch_size=32), state_path, resume=True)


def test_saving_is_atomic_and_leaves_no_temporary_files(tmp_path: Path) -> None:
    state_path = state_path_for(tmp_path / "model.pt", "dae")
    assert state_path.name == "model.pt.dae.state"
    state = fit(
        _network(),
        _mse,
        _regression_data(64, 0),
        _regression_data(32, 1),
        StageSettings("dae", epochs=1, batch_size=64),
        setup_distributed("cpu"),
    )
    for _ in range(3):
        save_state(state, state_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.pt.dae.state"]
    assert load_state(state_path).epochs_done == 1


@pytest.mark.parametrize("gru_flavour", ["torch", "keras_reset_before"])
def test_chunked_speech_encoder_equals_speech_e_on_each_window(gru_flavour: str) -> None:
    import numpy as np

    from gesture_robot.model.chunked import ChunkedSpeechEncoder
    from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig
    from gesture_robot.model.train_data import ChunkSource, WindowSource

    torch.manual_seed(0)
    encoder = SpeechEncoder(
        SpeechEncoderConfig(n_features=5, frame_widths=(8, 8), gru_units=6, output_size=3, gru_flavour=gru_flavour)
    ).eval()
    rng = np.random.default_rng(0)
    features = [rng.normal(size=(40, 5)).astype(np.float32), rng.normal(size=(25, 5)).astype(np.float32)]
    targets, pad = torch.randn(65, 3), np.full(5, -1.0, np.float32)
    windows = WindowSource(features, targets, 3, 2, pad)
    chunks = ChunkSource(windows, chunk_frames=10)
    # take 0 tiles as 0, 10, 20, 30; take 1 (from frame 40) as 40, 50 and 55 (aligned to its end)
    assert chunks.chunk_starts.tolist() == [0, 10, 20, 30, 40, 50, 55]
    picked = torch.tensor([1, 6])
    chunk_inputs, chunk_targets = chunks.batch(picked, torch.device("cpu"))
    rows = (chunks.chunk_starts[picked][:, None] + torch.arange(10)).reshape(-1)
    window_inputs, window_targets = windows.batch(rows, torch.device("cpu"))
    with torch.no_grad():
        chunked = ChunkedSpeechEncoder(encoder, 6)(chunk_inputs)
        plain = encoder(window_inputs)
    assert torch.allclose(chunked, plain, atol=1e-5)
    assert torch.equal(chunk_targets, window_targets)
