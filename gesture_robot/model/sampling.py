"""Sampling varied gestures: an autoregressive mixture density model over the DAE's representation.

The paper's SpeechE is a regression: trained with MSE, it predicts the mean of whatever motion
the audio allows, and so holds one averaged pose where people make different gestures (its
Sec. 6 names a probabilistic model of the representation as the cure). This model draws the
representation instead:

    p(z_t | speech, z_{<t}) = sum_k pi_k N(z_t; z_{t-1} + delta_k, diag(sigma_k²))

with (pi, delta, sigma) = MLP(h_t, z~_t, z_{t-1}, z_{t-1} - z_{t-2}), where h_t is SpeechE's
speech encoding (its post-GRU features, the input of its output layer) and z~_t its regression
output, both for the same context window (same lookahead), and z_{t-1}, z_{t-2} are the model's
own previous draws, so consecutive frames stay coherent. Why a mixture density network (Bishop
1994) and not a conditional VAE: the choices a speaker makes (which hand, which shape, when to
start a stroke) are discrete modes of the next step, which a K-component mixture represents
exactly and samples in one step with no latent inference; training is exact maximum likelihood.
The numbers that chose K are in the default model's card.

Drawing: component k ~ pi, then z_t = z_{t-1} + delta_k + T sigma_k eps (T the temperature);
T = 0 gives the mixture mean sum_k pi_k (z_{t-1} + delta_k), deterministic. With `smoothing`
s > 0 (a setting of the trained model, chosen by measured jerk) what goes to MotionD is a
one-pole low-pass of the draws, y_t = y_{t-1} + (1 - s)(z_t - y_{t-1}), while the history stays
the draws themselves (damping the history would damp the dynamics the model learned): SpeechE's
frame-to-frame jitter, which the draws inherit through z~, is damped there (a lag of
s / (1 - s) frames of 50 ms). `spread` widens every learned sigma (times the temperature): a
model fitted with the true history (teacher forcing) learns the spread of one step given a
perfect past, and its free-running draws come out less varied than the data (exposure bias);
the default model's spread is chosen by the gesture statistics of its free-running draws.
`persistence` p keeps the previous frame's component with probability p (while the network still
gives it at least `persistence_min_weight`, by default `PERSISTENCE_MIN_WEIGHT`), else draws k ~ pi
anew: the components are the kinds of next step (this hand lifts, that one sweeps), a movement phase
spans several frames (a stroke 0.3-0.5 s, McNeill 1992; Kita, van Gijn & van der Hulst 1998), and
choosing the component afresh every 50 ms alternates between modes, whose steps then average out
into the motion they share (both arms half lifting together). A self-transition bias on the chain of
component choices is the "sticky" hidden Markov model's remedy for fast mode switching (Fox,
Sudderth, Jordan & Willsky 2011, Annals of Applied Statistics 5: 1020-1056); here it acts only at
drawing. The expected run of one component is 1 / (1 - p) frames. A higher `persistence_min_weight`
lets the network end a kept movement sooner: where speech stops the kept step's weight may fall and
the chain then follows the network (the default model's card measures it on recorded speech). z_t is clipped to
[-1, 1], the range of MotionE's tanh, so MotionD only ever decodes representations of the kind
it was trained on. A fixed seed makes every run reproducible (`SamplingOptions`); the
generator restarts at each utterance (`reset`). The seed and temperature used when no command
names any are the config's (`config.default_sampling()`); this layer only takes them, as a
`SamplingOptions` (`gesture_robot.sampling_options`, below both the config and the model).

This module is numpy only (the streaming path imports no torch); the torch network that is
trained is `sampler.GestureSampler`, with the same parameter names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gesture_robot.model.json_record import JsonRecord
from gesture_robot.ranges import sampler_setting_problem
from gesture_robot.sampling_options import SamplingOptions

#: The range of MotionE's tanh output.
REPRESENTATION_LIMIT = 1.0
#: log sigma is kept in [LOG_SIGMA_MIN, LOG_SIGMA_MAX] (numerical floor; a step never spreads over
#: more than the whole representation range).
LOG_SIGMA_MIN, LOG_SIGMA_MAX = -7.0, 0.0
#: A persisting component is given up once the network weights it below this (it no longer fits the
#: speech and history, so the chain follows the network): the default of `persistence_min_weight`,
#: which files from before that setting existed draw with.
PERSISTENCE_MIN_WEIGHT = 0.02
#: The settings of a trained sampler that act only when drawing (set by train --stage sampler, kept in the file).
SETTINGS = ("smoothing", "spread", "persistence", "persistence_min_weight")


@dataclass(frozen=True)
class SamplerConfig(JsonRecord):
    """Widths: speech encoding (SpeechE's GRU units), representation (the DAE bottleneck), the MLP's
    hidden layers, and the number of mixture components."""

    encoding_size: int
    representation_size: int
    hidden_widths: tuple[int, ...] = (128, 128)
    components: int = 4
    smoothing: float = 0.0  # 0..1: each output moves (1 - smoothing) of the way to its draw
    spread: float = 1.0  # every learned sigma is multiplied by this (and by the temperature)
    persistence: float = 0.0  # 0..1: probability of keeping the previous frame's component
    persistence_min_weight: float = PERSISTENCE_MIN_WEIGHT  # a kept component is given up below this weight

    def __post_init__(self) -> None:
        for name in SETTINGS:
            problem = sampler_setting_problem(name, getattr(self, name))
            if problem is not None:
                raise ValueError(f"sampler {name} {problem}")

    @property
    def input_size(self) -> int:
        return self.encoding_size + 3 * self.representation_size

    @property
    def output_size(self) -> int:
        return self.components * (1 + 2 * self.representation_size)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "SamplerConfig":
        return cls(
            int(values["encoding_size"]),
            int(values["representation_size"]),
            tuple(int(w) for w in values["hidden_widths"]),
            int(values["components"]),
            float(values.get("smoothing", 0.0)),
            float(values.get("spread", 1.0)),
            float(values.get("persistence", 0.0)),
            float(values.get("persistence_min_weight", PERSISTENCE_MIN_WEIGHT)),
        )


def split_outputs(outputs: np.ndarray, config: SamplerConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(..., output_size) -> logits (..., K), deltas (..., K, D), log sigmas (..., K, D) (clipped)."""
    k, d = config.components, config.representation_size
    logits = outputs[..., :k]
    deltas = outputs[..., k : k + k * d].reshape(*outputs.shape[:-1], k, d)
    log_sigmas = np.clip(outputs[..., k + k * d :].reshape(*outputs.shape[:-1], k, d), LOG_SIGMA_MIN, LOG_SIGMA_MAX)
    return logits, deltas, log_sigmas


def sampler_inputs(
    encoding: np.ndarray, regression: np.ndarray, previous: np.ndarray, before_previous: np.ndarray
) -> np.ndarray:
    """The network's input: [h_t, z~_t, z_{t-1}, z_{t-1} - z_{t-2}] (last axis)."""
    return np.concatenate([encoding, regression, previous, previous - before_previous], axis=-1)


def _float32(value: Any) -> np.ndarray:
    """A torch tensor or an array as float32 numpy (this module never imports torch)."""
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=np.float32)


class FrozenSampler:
    """Inference of a trained sampler in numpy, one frame at a time (offline and streaming alike)."""

    def __init__(self, config: dict[str, Any], sampler: Any, options: SamplingOptions):
        """config: `SamplerConfig.to_dict()`; sampler: the `GestureSampler` module or a checkpoint's
        `ArrayTree` of it (the same attribute names); options: the seed and temperature to draw with."""
        self.config = SamplerConfig.from_dict(config)
        self.options = options
        # GestureSampler.mlp is Sequential(Linear, ReLU, ..., Linear): the layers with weights are the Linears.
        self._layers = [
            (np.ascontiguousarray(_float32(layer.weight).T), _float32(layer.bias))
            for layer in sampler.mlp
            if hasattr(layer, "weight")
        ]
        if (
            self._layers[0][0].shape[0] != self.config.input_size
            or self._layers[-1][0].shape[1] != self.config.output_size
        ):
            raise ValueError(
                f"sampler weights {self._layers[0][0].shape} ... {self._layers[-1][0].shape} do not fit "
                f"its config ({self.config.input_size} in, {self.config.output_size} out)"
            )
        self.reset()

    def reset(self) -> None:
        """A new utterance: the generator restarts from the seed and the history is empty."""
        self._rng = np.random.default_rng(self.options.seed)
        self._previous: np.ndarray | None = None
        self._before_previous: np.ndarray | None = None
        self._output: np.ndarray | None = None
        self._component: int | None = None

    def _outputs(self, x: np.ndarray) -> np.ndarray:
        for i, (matrix, offset) in enumerate(self._layers):
            x = x @ matrix + offset
            if i < len(self._layers) - 1:
                x = np.maximum(x, 0.0)
        return x

    def _component_for(self, weights: np.ndarray) -> int:
        """k ~ pi, or the previous frame's component with probability `persistence` while it
        keeps at least `persistence_min_weight` (no extra draw at persistence 0: older draws stay)."""
        k = int(self._rng.choice(len(weights), p=weights))
        persistence = self.config.persistence
        if (
            persistence > 0.0
            and self._component is not None
            and weights[self._component] >= self.config.persistence_min_weight
            and self._rng.random() < persistence
        ):
            k = self._component
        self._component = k
        return k

    def step(self, encoding: np.ndarray, regression: np.ndarray) -> np.ndarray:
        """One frame: SpeechE's encoding h_t (H,) and regression z~_t (D,) -> drawn z_t (D,) float32.

        The first frame of an utterance starts its history at the regression output."""
        if self._previous is None or self._before_previous is None:
            self._previous = self._before_previous = np.clip(regression, -REPRESENTATION_LIMIT, REPRESENTATION_LIMIT)
        x = sampler_inputs(encoding, regression, self._previous, self._before_previous)
        logits, deltas, log_sigmas = split_outputs(self._outputs(x.astype(np.float32)), self.config)
        weights = np.exp(logits - logits.max())
        weights /= weights.sum()
        temperature = self.options.temperature * self.config.spread
        if temperature == 0.0:
            z = self._previous + weights @ deltas
        else:
            k = self._component_for(weights)
            noise = np.asarray(self._rng.standard_normal(size=deltas.shape[1])).astype(np.float32)
            z = self._previous + deltas[k] + temperature * np.exp(log_sigmas[k]) * noise
        z = np.clip(np.asarray(z), -REPRESENTATION_LIMIT, REPRESENTATION_LIMIT).astype(np.float32)
        self._before_previous, self._previous = self._previous, z
        if self._output is None or self.config.smoothing == 0.0:
            self._output = z
        else:
            self._output = np.asarray(self._output + (1.0 - self.config.smoothing) * (z - self._output), np.float32)
        return self._output
