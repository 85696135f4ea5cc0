"""Speech in, 20 fps feature frames out (see ARCHITECTURE.md, "Audio and features")."""

from gesture_robot.audio.extract import extract_features
from gesture_robot.audio.loading import load_audio
from gesture_robot.audio.recipes import RECIPES, FeatureRecipe

__all__ = ["RECIPES", "FeatureRecipe", "extract_features", "load_audio"]
