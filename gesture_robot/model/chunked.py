"""SpeechE over chunks of consecutive frames: per-frame work runs once per frame, not per window.

Training the paper's SpeechE on independent 61-frame windows repeats everything that depends on
one frame alone (two FC layers and the GRU's input projection, about two thirds of the
arithmetic) 61 times per frame. On a chunk of consecutive frames the windows overlap: window c
of a chunk reads frames c .. c + W - 1 of the padded chunk, so step t of every window is frame
c + t. This module runs the FC layers and the input projection on the chunk's frames once and
runs only the recurrence (on slices of the projected frames) and the output layers per window.
The network and its weights are SpeechE's own (the results equal `SpeechEncoder.forward` on each
window); what changes is which frames share a batch (runs instead of scattered frames) and that
a frame's dropout mask is shared by the windows that contain it.
"""

from __future__ import annotations

import torch
from torch import nn

from gesture_robot.model.speech_encoder import SpeechEncoder, TorchGRU


class ChunkedSpeechEncoder(nn.Module):
    """(B, chunk + W - 1, F) padded chunk frames -> (B * chunk, output_size), W = window frames."""

    def __init__(self, encoder: SpeechEncoder, window_frames: int):
        super().__init__()
        self.encoder = encoder
        self.window_frames = int(window_frames)

    def forward(self, chunk_frames: torch.Tensor) -> torch.Tensor:
        hidden = self.encoder.frame_layers(chunk_frames)                        # (B, S, H)
        if isinstance(self.encoder.gru, TorchGRU):
            state = self._torch_gru_over_windows(self.encoder.gru.gru, hidden)
        else:  # the Keras cell: unfold the windows and let it run them
            windows = hidden.unfold(1, self.window_frames, 1)                   # (B, chunk, H, W)
            windows = windows.permute(0, 1, 3, 2).reshape(-1, self.window_frames, hidden.shape[-1])
            state = self.encoder.gru(windows)
        return self.encoder.from_state(state)                                   # (B * chunk, out)

    def _torch_gru_over_windows(self, gru: nn.GRU, hidden: torch.Tensor) -> torch.Tensor:
        """Last state of torch's GRU equations over every window, inputs projected once per frame.

        hidden (B, S, H) -> state (B * chunk, units); gate order r, z, n as in `torch.nn.GRU`.
        """
        units = gru.hidden_size
        projected = nn.functional.linear(hidden, gru.weight_ih_l0, gru.bias_ih_l0)   # (B, S, 3 units)
        batch, span, _ = projected.shape
        n_windows = span - self.window_frames + 1
        state = projected.new_zeros(batch * n_windows, units)
        for step in range(self.window_frames):
            inputs = projected[:, step:step + n_windows].reshape(batch * n_windows, 3 * units)
            recurrent = nn.functional.linear(state, gru.weight_hh_l0, gru.bias_hh_l0)
            reset_update = torch.sigmoid(inputs[:, :2 * units] + recurrent[:, :2 * units])
            reset, update = reset_update[:, :units], reset_update[:, units:]
            candidate = torch.tanh(inputs[:, 2 * units:] + reset * recurrent[:, 2 * units:])
            state = candidate + update * (state - candidate)
        return state
