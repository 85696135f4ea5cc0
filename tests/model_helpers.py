"""A small real gesture model with random weights, for tests that need some model of a given shape.

What it predicts does not matter to them; what does is that it is a real `GestureModel` (it
saves, loads, streams and retargets like a trained one) whose recipe, joints, windows and sizes
the test chooses. Its weights are torch's own initialisation: seed torch first for the same ones.
"""

from __future__ import annotations

import numpy as np

from gesture_robot.audio import FeatureRecipe
from gesture_robot.model.autoencoder import MotionAutoencoder, MotionAutoencoderConfig, PoseNormalisation
from gesture_robot.model.gesture_model import GestureModel
from gesture_robot.model.skeleton import Skeleton
from gesture_robot.model.speech_encoder import SpeechEncoder, SpeechEncoderConfig


def random_gesture_model(
    recipe: FeatureRecipe,
    skeleton: Skeleton,
    past_frames: int = 1,
    future_frames: int = 1,
    frame_widths: tuple[int, ...] = (8,),
    gru_units: int = 4,
    gru_flavour: str = "torch",
    bottleneck: int | None = None,
    mean_pose: np.ndarray | None = None,
) -> GestureModel:
    """SpeechE sized for `recipe`, then MotionD from a `bottleneck`-wide representation, or (None)
    the baseline predicting the poses itself; poses normalised around `mean_pose` (J, 3) (default
    zeros) with unit scale; silence pads with zero features."""
    n_pose = 3 * len(skeleton.joint_names)
    mean = np.zeros(n_pose) if mean_pose is None else mean_pose.reshape(-1)
    normalisation = PoseNormalisation(mean, np.ones(n_pose))
    encoder = SpeechEncoder(
        SpeechEncoderConfig(
            n_features=recipe.n_features,
            frame_widths=frame_widths,
            gru_units=gru_units,
            gru_flavour=gru_flavour,
            output_size=n_pose if bottleneck is None else bottleneck,
        )
    )
    autoencoder = None
    if bottleneck is not None:
        autoencoder = MotionAutoencoder(MotionAutoencoderConfig(n_pose, bottleneck, None), normalisation)
    return GestureModel(
        encoder,
        recipe=recipe,
        skeleton=skeleton,
        past_frames=past_frames,
        future_frames=future_frames,
        pad_frame=np.zeros(recipe.n_features, np.float32),
        motion_autoencoder=autoencoder,
        normalisation=normalisation if autoencoder is None else None,
    )
