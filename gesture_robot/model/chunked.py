"""SpeechE over chunks of consecutive frames: the per-frame FC layers run once per frame.

Training the paper's SpeechE on independent 61-frame windows repeats the per-frame FC layers
61 times per frame. On a chunk of consecutive frames the windows overlap, so this module runs
the FC layers on the chunk's padded frames once, unfolds the windows of their output and runs
the GRU (torch's fused kernel) and the output layers per window. The network and its weights
are SpeechE's own; what changes is which frames share a batch (runs instead of scattered
frames) and that a frame's dropout mask is shared by the windows that contain it.
(`SpeechEncoder.per_frame` would also share the GRU's input projection, but its recurrence is a
Python loop whose backward pass is slower on a CPU than the fused GRU.)
"""

from __future__ import annotations

import torch
from torch import nn

from gesture_robot.model.speech_encoder import SpeechEncoder


class ChunkedSpeechEncoder(nn.Module):
    """(B, chunk + W - 1, F) padded chunk frames -> (B * chunk, output_size), W = window frames."""

    def __init__(self, encoder: SpeechEncoder, window_frames: int):
        super().__init__()
        self.encoder = encoder
        self.window_frames = int(window_frames)

    def forward(self, chunk_frames: torch.Tensor) -> torch.Tensor:
        hidden = self.encoder.frame_layers(chunk_frames)                        # (B, S, H)
        windows = hidden.unfold(1, self.window_frames, 1)                       # (B, chunk, H, W)
        windows = windows.permute(0, 1, 3, 2).reshape(-1, self.window_frames, hidden.shape[-1])
        return self.encoder.from_state(self.encoder.gru(windows))               # (B * chunk, out)
