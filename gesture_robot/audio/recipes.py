"""Feature recipes: plain, serialisable descriptions of how speech becomes 20 fps feature frames.

A recipe is data (frozen dataclasses of numbers and strings), stored inside every checkpoint so a
model always gets the features it was trained on. `RECIPES` holds the paper's inputs (Kucherenko
et al., IVA 2019, Section 3.2: MFCC, spectrogram, prosody and their combinations) and
`iva19_trinity`, the exact recipe of the authors' published English model
(see ../shared/reference/iva19_trinity/README.md).

Columns are the components in `components` order; combined recipes are cut to the shortest
component (as the authors' `shorten`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

from gesture_robot.audio.praat_settings import PraatSettings
from gesture_robot.errors import ConfigError

PAD_KINDS = ("silence", "iva19_silence")
#: More shifts than this are closer together than 1 ms at 20 fps: no steadier, only slower.
MAX_ANALYSIS_PHASES = 32


def _fail(key: str, problem: str, fix: str) -> None:
    raise ConfigError(None, f"recipe.{key}", problem, fix)


def _check_rate(key: str, hop_seconds: float, factor: int, fps: float) -> None:
    if abs(hop_seconds * factor * fps - 1.0) > 1e-6:
        _fail(
            key,
            f"hop {hop_seconds} s x {factor} frames gives {1 / (hop_seconds * factor):.3f} fps, not the recipe's {fps}",
            "make hop_seconds x factor equal 1 / fps",
        )


@dataclass(frozen=True)
class MfccParams:
    """MFCC as python_speech_features computes it (see `gesture_robot.audio.mfcc`).

    `sample_scale` multiplies the float samples first: 32768 turns [-1, 1] back into the raw
    int16 values the authors fed in. `framing` "pad_end" is the library's (last frames zero-padded),
    "valid" keeps only whole frames. `decimation` "pick" keeps frames 0, k, 2k ... ("[0::3]"),
    "mean" averages blocks of k frames.
    """

    window_seconds: float
    hop_seconds: float
    n_ceps: int = 26
    n_filters: int = 26
    n_fft: int = 512
    preemphasis: float = 0.97
    ceplifter: float = 22.0
    append_energy: bool = True
    window: str = "rectangular"
    framing: str = "pad_end"
    decimation: str = "pick"
    decimation_factor: int = 3
    sample_scale: float = 1.0

    #: Silence's features stand beyond a context window's edge (`audio.windows`).
    pads_from_recording: ClassVar[bool] = True
    #: Steadied inference shifts this analysis per phase (`model.steadied`).
    shared_across_phases: ClassVar[bool] = False

    @property
    def n_columns(self) -> int:
        return self.n_ceps

    @property
    def lookahead_seconds(self) -> float:
        """Audio past a frame's start the stream needs before emitting it: one analysis window."""
        return self.window_seconds

    def validate(self, fps: float, sample_rate: int) -> None:
        if self.framing not in ("pad_end", "valid"):
            _fail("mfcc.framing", f"unknown framing '{self.framing}'", "use 'pad_end' or 'valid'")
        if self.decimation not in ("pick", "mean"):
            _fail("mfcc.decimation", f"unknown decimation '{self.decimation}'", "use 'pick' or 'mean'")
        if self.window not in ("rectangular", "hamming"):
            _fail("mfcc.window", f"unknown window '{self.window}'", "use 'rectangular' or 'hamming'")
        if self.n_ceps > self.n_filters:
            _fail(
                "mfcc.n_ceps", f"{self.n_ceps} coefficients from {self.n_filters} filters", "keep n_ceps <= n_filters"
            )
        _check_rate("mfcc.hop_seconds", self.hop_seconds, self.decimation_factor, fps)


@dataclass(frozen=True)
class SpectrogramParams:
    """Log mel spectrogram: `n_mels` bands between `fmin_hz` and `fmax_hz`, power averaged over
    `average_frames` frames of `window_seconds` every `hop_seconds`."""

    n_mels: int = 64
    window_seconds: float = 0.005
    hop_seconds: float = 0.005
    n_fft: int = 512
    fmin_hz: float = 20.0
    fmax_hz: float = 8000.0
    average_frames: int = 10
    log_floor: float = 1e-10

    pads_from_recording: ClassVar[bool] = True
    shared_across_phases: ClassVar[bool] = False

    @property
    def n_columns(self) -> int:
        return self.n_mels

    @property
    def lookahead_seconds(self) -> float:
        return self.window_seconds

    def validate(self, fps: float, sample_rate: int) -> None:
        if self.fmax_hz > sample_rate / 2:
            _fail(
                "spectrogram.fmax_hz",
                f"{self.fmax_hz} Hz is above Nyquist ({sample_rate / 2} Hz)",
                "lower fmax_hz or raise sample_rate",
            )
        _check_rate("spectrogram.hop_seconds", self.hop_seconds, self.average_frames, fps)


@dataclass(frozen=True)
class ProsodyParams:
    """Praat prosody [E, dE, P, dP] every `step_seconds`, averaged over `average_frames`.

    `scope` "whole" analyses the whole signal at once (the authors' way; not streamable),
    "segments" analyses fixed `segment_seconds` pieces with `margin_seconds` context each side
    (streams exactly; see `gesture_robot.audio.prosody`).
    """

    step_seconds: float
    average_frames: int
    scope: str = "segments"
    segment_seconds: float = 0.5
    margin_seconds: float = 0.5
    pitch_floor_hz: float = 75.0
    pitch_ceiling_hz: float = 600.0
    intensity_min_pitch_hz: float = 100.0
    energy_offset: float = 3.0
    pitch_offset: float = 4.0

    #: Prosody is 0 beyond a context window's edge (the authors' pad), not silence's Praat output.
    pads_from_recording: ClassVar[bool] = False
    #: Shared by every phase of steadied inference: its frames average every 5.6 ms step of their
    #: 50 ms, so where the audio starts within a frame hardly moves them (`model.steadied`).
    shared_across_phases: ClassVar[bool] = True

    @property
    def n_columns(self) -> int:
        return 4  # [E, dE, P, dP]

    @property
    def praat(self) -> PraatSettings:
        """The settings of Praat's analyses: this recipe's fields of the same names."""
        return PraatSettings(**{f.name: getattr(self, f.name) for f in dataclasses.fields(PraatSettings)})

    @property
    def lookahead_seconds(self) -> float:
        """A whole segment and its margin must be heard before Praat analyses it."""
        return self.segment_seconds + self.margin_seconds

    def validate(self, fps: float, sample_rate: int) -> None:
        if self.scope not in ("whole", "segments"):
            _fail("prosody.scope", f"unknown scope '{self.scope}'", "use 'whole' or 'segments'")
        if self.margin_seconds < self.step_seconds or self.segment_seconds < self.step_seconds:
            _fail(
                "prosody.margin_seconds",
                "segments and margins must be at least one step long",
                f"use at least {self.step_seconds} s",
            )
        _check_rate("prosody.step_seconds", self.step_seconds, self.average_frames, fps)


@dataclass(frozen=True)
class FeatureRecipe:
    """How audio at `sample_rate` becomes `n_features` columns at `fps` frames per second.

    `pad` says what lies beyond the edges of a context window: "silence" (the features of
    digital silence, prosody 0: `silence_pad_frame`) or "iva19_silence" (the first MFCC frame of
    the authors' silence.wav, then four zeros: `iva19_pad_frame`); `pad_frame_for` picks it.

    `analysis_phases` (K): how many sub-frame shifts of the feature analysis steadied inference
    averages the model's output over (`gesture_robot.model.steadied`); 1 is the plain single
    analysis. Recipes whose frames see all of their 1 / fps of audio need no more than 1.
    """

    name: str
    sample_rate: int
    components: tuple[str, ...]
    mfcc: MfccParams | None = None
    spectrogram: SpectrogramParams | None = None
    prosody: ProsodyParams | None = None
    fps: float = 20.0
    pad: str = "silence"
    analysis_phases: int = 1
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "components", tuple(self.components))
        validate_recipe(self)

    @property
    def n_features(self) -> int:
        return sum(component_width(self, name) for name in self.components)

    @property
    def work_period_seconds(self) -> float:
        """Audio time between two bursts of a stream's computation: one frame, or one Praat segment
        for segmented prosody (Praat runs once per segment, holding the GIL, then nothing until the
        next). A stream that keeps up with real time computes each burst within this much wall time,
        so a healthy stream is silent at most this long (the model watchdog's allowance, see
        `runtime.model_process.model_stall_limit_s`). Of a whole-scope recipe: its streaming twin's."""
        periods = [1.0 / self.fps]
        if self.prosody is not None and "prosody" in self.components:
            periods.append(self.prosody.segment_seconds)
        return max(periods)

    @property
    def streams_exactly(self) -> bool:
        """False where a stream must run a segmented twin (Praat over the whole file)."""
        return self.prosody is None or "prosody" not in self.components or self.prosody.scope != "whole"

    def streaming_twin(
        self, segment_seconds: float | None = None, margin_seconds: float | None = None
    ) -> "FeatureRecipe":
        """The recipe a stream computes: the same, with whole-file Praat made segmented.

        Segment and margin default to the recipe's; shorter ones lower the stream's latency
        (segment + margin) at the cost of less context for Praat. Exact recipes return themselves.
        """
        if self.streams_exactly:
            return self
        assert self.prosody is not None
        segmented = dataclasses.replace(
            self.prosody,
            scope="segments",
            segment_seconds=self.prosody.segment_seconds if segment_seconds is None else segment_seconds,
            margin_seconds=self.prosody.margin_seconds if margin_seconds is None else margin_seconds,
        )
        return dataclasses.replace(self, prosody=segmented)

    def column_slices(self) -> dict[str, slice]:
        """Where each component's columns lie in a feature frame."""
        slices, start = {}, 0
        for name in self.components:
            width = component_width(self, name)
            slices[name] = slice(start, start + width)
            start += width
        return slices

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict; `FeatureRecipe.from_dict(r.to_dict()) == r`."""
        out = dataclasses.asdict(self)
        out["components"] = list(self.components)
        out["n_features"] = self.n_features
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> "FeatureRecipe":
        """Rebuild a recipe (e.g. from a checkpoint); unknown or missing keys raise `ConfigError`."""
        return recipe_from_dict(data, source)


#: The feature components, one entry each: the name a recipe lists and its parameter class,
#: which knows its column count, look-ahead, checks and how it pads and steadies. To add one:
#: its module in audio/, its parameter class here, an entry below, and its stream builder in
#: `audio.extract.STREAM_BUILDERS` (tests/test_audio_features.py checks the two agree).
COMPONENTS: dict[str, type] = {"mfcc": MfccParams, "spectrogram": SpectrogramParams, "prosody": ProsodyParams}
COMPONENT_NAMES = tuple(COMPONENTS)


def component_width(recipe: FeatureRecipe, name: str) -> int:
    params = getattr(recipe, name)
    return params.n_columns if params is not None else 0


def validate_recipe(recipe: FeatureRecipe) -> None:
    """Reject recipes that could not produce consistent frames, naming the key and the fix."""
    if not isinstance(recipe.analysis_phases, int) or not 1 <= recipe.analysis_phases <= MAX_ANALYSIS_PHASES:
        _fail(
            "analysis_phases",
            f"{recipe.analysis_phases!r} is not a phase count",
            f"give an integer from 1 (single analysis) to {MAX_ANALYSIS_PHASES}",
        )
    if recipe.pad not in PAD_KINDS:
        _fail("pad", f"unknown pad '{recipe.pad}'", f"use one of {PAD_KINDS}")
    if not recipe.components:
        _fail("components", "no components", f"list one or more of {COMPONENT_NAMES}")
    for name in recipe.components:
        if name not in COMPONENT_NAMES:
            _fail("components", f"unknown component '{name}'", f"use one of {COMPONENT_NAMES}")
        if getattr(recipe, name) is None:
            _fail(name, f"component '{name}' is listed but has no parameters", f"give recipe.{name}")
    if recipe.sample_rate < 8000:
        _fail("sample_rate", f"{recipe.sample_rate} Hz is too low for speech features", "use 8000 Hz or more")
    for name in recipe.components:
        getattr(recipe, name).validate(recipe.fps, recipe.sample_rate)


def _params_from_dict(key: str, data: Any, source: str | None) -> Any:
    if data is None:
        return None
    kind = COMPONENTS[key]
    names = {f.name for f in dataclasses.fields(kind)}
    if not isinstance(data, dict):
        raise ConfigError(source, f"recipe.{key}", "must be a table of parameters", "store it as a dict")
    unknown = set(data) - names
    if unknown:
        raise ConfigError(
            source, f"recipe.{key}.{sorted(unknown)[0]}", "unknown parameter", f"known: {', '.join(sorted(names))}"
        )
    try:
        return kind(**data)
    except TypeError as exc:
        raise ConfigError(
            source, f"recipe.{key}", f"incomplete parameters ({exc})", "give every required key"
        ) from None


def recipe_from_dict(data: dict[str, Any], source: str | None = None) -> FeatureRecipe:
    names = {f.name for f in dataclasses.fields(FeatureRecipe)}
    unknown = set(data) - names - {"n_features"}
    if unknown:
        raise ConfigError(
            source, f"recipe.{sorted(unknown)[0]}", "unknown recipe key", f"known: {', '.join(sorted(names))}"
        )
    for required in ("name", "sample_rate", "components"):
        if required not in data:
            raise ConfigError(
                source, f"recipe.{required}", "missing", "store the full recipe (FeatureRecipe.to_dict())"
            )
    kwargs = {k: v for k, v in data.items() if k in names}
    for key in COMPONENTS:
        kwargs[key] = _params_from_dict(key, data.get(key), source)
    kwargs["components"] = tuple(kwargs["components"])
    try:
        recipe = FeatureRecipe(**kwargs)
    except ConfigError as exc:
        if source is not None and exc.path is None:
            raise ConfigError(source, exc.key, exc.problem, exc.fix) from None
        raise
    if "n_features" in data and int(data["n_features"]) != recipe.n_features:
        raise ConfigError(
            source,
            "recipe.n_features",
            f"says {data['n_features']} but the parameters give {recipe.n_features}",
            "re-save the recipe with FeatureRecipe.to_dict()",
        )
    return recipe


# --- The recipes -------------------------------------------------------------------------------

#: 16 kHz covers speech up to the spectrogram's 8 kHz top band (paper, Section 3.2).
PAPER_SAMPLE_RATE = 16000

#: Paper Section 3.2: 26 MFCCs, 20 ms window, 10 ms hop, averaged over 5 frames -> 20 fps.
#: Other MFCC settings follow python_speech_features' defaults, the library the authors used.
PAPER_MFCC = MfccParams(
    window_seconds=0.02, hop_seconds=0.01, n_ceps=26, framing="valid", decimation="mean", decimation_factor=5
)
#: Paper Section 3.2: 64 mel bands, 5 ms window and hop, 20 Hz..8 kHz, averaged over 10 -> 20 fps.
PAPER_SPECTROGRAM = SpectrogramParams()
#: Paper Section 3.2: Praat energy / log F0 and derivatives every 5 ms, averaged over 10 -> 20 fps.
#: Segmented (streams exactly): 0.25 s pieces with 0.25 s context each side, 0.5 s of latency;
#: the context is over 6 times Praat's 40 ms pitch window (3 periods of the 75 Hz floor).
PAPER_PROSODY = ProsodyParams(
    step_seconds=0.005, average_frames=10, scope="segments", segment_seconds=0.25, margin_seconds=0.25
)

#: The published model's recipe, as ../shared/reference/iva19_trinity/README.md states it: raw int16
#: values, winlen / winstep / numcep as given, every 3rd frame, and "that function's other defaults"
#: (nfilt 26, nfft 512, preemph 0.97, ceplifter 22, appendEnergy, a rectangular window, the last
#: frames zero-padded), which are `MfccParams`' own.
IVA19_MFCC = MfccParams(
    window_seconds=0.06666666666, hop_seconds=0.0166666666, n_ceps=26, decimation_factor=3, sample_scale=32768.0
)
#: `scope="whole"` is what the authors computed (up to `prosody.WHOLE_SCOPE_MAX_SECONDS`; a longer
#: file is analysed in pieces that long, to bound memory). A stream runs the segmented twin; a 1 s margin
#: keeps it within ~0.1 % of the feature range for energy and moves log F0 on ~1 % of frames
#: (measured on golden/synthetic_voice_44k.wav).
IVA19_PROSODY = ProsodyParams(
    step_seconds=5.555555555 / 1000, average_frames=9, scope="whole", segment_seconds=0.5, margin_seconds=1.0
)

#: Steadied inference for the published model: its MFCC reads 11.6 ms of each 50 ms frame, so its
#: output is averaged over 8 shifted analyses, the fewest that keep the motion the same under every
#: sub-frame delay: median correlation of the motion with that for the audio delayed by 0.5 / 1 /
#: 2.3 / 5 / 10 / 25 ms, on 26 s of recorded human speech at 44.1 kHz (alsa-utils' prompts and
#: their reversal, 2026-12-22): K = 1: 0.84 / 0.78 / 0.70 / 0.74 / 0.74 / 0.67; K = 4: 0.96 / 0.93 /
#: 0.91 / 0.92 / 0.90 / 0.98; K = 6: 0.97 / 0.96 / 0.96 / 0.95 / 0.949 / 0.99; K = 8: 0.98 / 0.97 /
#: 0.97 / 0.97 / 0.97 / 0.99 (goal >= 0.95 at every delay). Cost: streaming CPU per pose 3.1 / 4.5 /
#: 6.9 ms at K = 1 / 4 / 8 (2026-12-15, `gesture-robot bench --only steadied`, which measures both
#: again). Card: gesture_robot/data/iva19_trinity.md.
IVA19_ANALYSIS_PHASES = 8


def _recipe(name: str, components: tuple[str, ...], description: str) -> FeatureRecipe:
    return FeatureRecipe(
        name=name,
        sample_rate=PAPER_SAMPLE_RATE,
        components=components,
        mfcc=PAPER_MFCC if "mfcc" in components else None,
        spectrogram=PAPER_SPECTROGRAM if "spectrogram" in components else None,
        prosody=PAPER_PROSODY if "prosody" in components else None,
        description=description,
    )


RECIPES: dict[str, FeatureRecipe] = {
    "mfcc": _recipe("mfcc", ("mfcc",), "26 MFCCs, 20 ms / 10 ms, mean of 5 -> 20 fps (paper)"),
    "spectrogram": _recipe("spectrogram", ("spectrogram",), "64-band log mel, 5 ms, mean of 10 -> 20 fps (paper)"),
    "prosody": _recipe("prosody", ("prosody",), "Praat energy, dE, log F0, dF0, 5 ms, mean of 10 (paper)"),
    "mfcc+prosody": _recipe("mfcc+prosody", ("mfcc", "prosody"), "MFCC then prosody (paper)"),
    "spectrogram+prosody": _recipe(
        "spectrogram+prosody", ("spectrogram", "prosody"), "spectrogram then prosody (paper)"
    ),
    "iva19_trinity": FeatureRecipe(
        name="iva19_trinity",
        sample_rate=44100,
        components=("mfcc", "prosody"),
        mfcc=IVA19_MFCC,
        prosody=IVA19_PROSODY,
        pad="iva19_silence",
        analysis_phases=IVA19_ANALYSIS_PHASES,
        description="the authors' published English model: python_speech_features MFCC on int16 "
        "values [0::3] + whole-file Praat prosody, 44.1 kHz",
    ),
}
