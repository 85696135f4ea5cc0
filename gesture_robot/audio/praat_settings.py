"""The settings of Praat's pitch and intensity analyses, in a module of their own: the prosody
features (`prosody`) and the two analyses that compute them piece by piece (`praat_pitch`,
`praat_intensity`) all read them, and none of those needs the others to name them."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PraatSettings:
    """Praat analysis parameters (Praat's own defaults for pitch floor / ceiling and intensity)."""

    step_seconds: float
    pitch_floor_hz: float = 75.0  # Praat "To Pitch" default
    pitch_ceiling_hz: float = 600.0  # Praat "To Pitch" default
    intensity_min_pitch_hz: float = 100.0  # Praat "To Intensity" default
