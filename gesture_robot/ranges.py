"""Valid ranges of the settings a user gives, one home each.

`config.py` validates config files and command-line overrides against them; the layers that
take the values (`MotionLimiter`, `GestureController`, the control API) check the same numbers
again, so a value that passes here can never be refused lower down and the reverse.
"""

from __future__ import annotations

import math
from typing import Literal, get_args

#: Control loop rate (Hz). Below 20 Hz the loop would run slower than the model's 20 fps frames
#: and skip some; above 1000 Hz a cycle is shorter than a USB-serial adapter's latency timer at
#: its lowest (1 ms, robot/latency.py), so no write to a real bus could finish inside it.
CONTROL_RATE_RANGE_HZ = (20.0, 1000.0)
#: Gesture amplitude around the rest pose: 0 holds rest, 1 is the model's own size, 1.5 exaggerates.
AMPLITUDE_RANGE = (0.0, 1.5)
#: The pose of silence: hold the rest pose, or a slow breathing sway around it.
IdleMode = Literal["rest", "breathe"]
IDLE_MODES: tuple[IdleMode, ...] = get_args(IdleMode)
#: A sampling model's temperature: 0 (the mixture mean) to 3 (three times the learned spread).
TEMPERATURE_RANGE = (0.0, 3.0)
#: A trained sampler's settings (`model/sampling.py` says what each does), as (low, high, whether low
#: itself is allowed, whether high is): smoothing and persistence are fractions below 1 (at 1 the output, or
#: the component, would never change); spread multiplies every learned sigma, up to 3 (as the
#: temperature), and 0 would make the draws the mixture mean, which temperature 0 already gives; the
#: persistence's minimum weight is a fraction below 1 (at 1 no component would ever be kept).
SAMPLER_SETTING_RANGES: dict[str, tuple[float, float, bool, bool]] = {
    "smoothing": (0.0, 1.0, True, False),
    "spread": (0.0, 3.0, False, True),
    "persistence": (0.0, 1.0, True, False),
    "persistence_min_weight": (0.0, 1.0, True, False),
}


def control_period_range_s() -> tuple[float, float]:
    """(shortest, longest) control period in seconds: `CONTROL_RATE_RANGE_HZ` inverted."""
    return 1.0 / CONTROL_RATE_RANGE_HZ[1], 1.0 / CONTROL_RATE_RANGE_HZ[0]


def control_period_ok(period_s: float) -> bool:
    """True when `period_s` is a control period the project supports (finite, inside the range)."""
    shortest, longest = control_period_range_s()
    return math.isfinite(period_s) and shortest * (1 - 1e-9) <= period_s <= longest * (1 + 1e-9)


def amplitude_ok(amplitude: float) -> bool:
    return math.isfinite(amplitude) and AMPLITUDE_RANGE[0] <= amplitude <= AMPLITUDE_RANGE[1]


def temperature_problem(temperature: float) -> str | None:
    """Why `temperature` is not a sampling temperature (outside `TEMPERATURE_RANGE`), or None."""
    low, high = TEMPERATURE_RANGE
    if math.isfinite(temperature) and low <= temperature <= high:
        return None
    return f"{temperature} is outside {low:g}..{high:g}"


def sampler_setting_problem(name: str, value: float) -> str | None:
    """Why `value` is not a valid sampler setting `name` (`SAMPLER_SETTING_RANGES`), or None."""
    low, high, low_allowed, high_allowed = SAMPLER_SETTING_RANGES[name]
    inside = (low <= value if low_allowed else low < value) and (value <= high if high_allowed else value < high)
    if math.isfinite(value) and inside:
        return None
    excluded = f"{low:g} excluded" if not low_allowed else f"{high:g} excluded"
    return f"{value} is outside {low:g}..{high:g} ({excluded})"
