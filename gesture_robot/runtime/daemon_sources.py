"""Where a live daemon's speech comes from: the features+model process for the input (a file or
the microphone) and, beside it, speak mode and the words' gestures for what the robot says.

Apart from `runtime.daemon` so that the options' mapping onto the model process's specs is read
in one place, and so the live speech parts are made together: speak mode retargets with its own
retargeter (it prepares a whole utterance at once, off the control thread) while the control
loop's retargeter lays live words over each pose.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gesture_robot.model.steadied import phases_for
from gesture_robot.runtime.daemon_parts import built
from gesture_robot.runtime.model_child import ModelSpec, SourceSpec
from gesture_robot.runtime.model_process import ModelProcess
from gesture_robot.runtime.say import DaemonWords, WordRetargeter
from gesture_robot.runtime.speak import SpeakMode
from gesture_robot.runtime.wiring import make_retargeter

if TYPE_CHECKING:
    from gesture_robot.runtime.clocks import Clock
    from gesture_robot.runtime.daemon_options import DaemonOptions
    from gesture_robot.runtime.daemon_parts import DaemonParts

#: Silence appended to an --input file so the lookahead flushes and the robot ends at rest.
FILE_TRAILING_SILENCE_S = 2.5


def model_process_specs(options: DaemonOptions) -> tuple[ModelSpec, SourceSpec]:
    """What the model process loads and what it listens to, as the options and the config say."""
    config = options.config
    audio, model = config.audio, config.model
    live = options.live_source
    source = SourceSpec(
        input_path=str(options.input_path) if options.input_path else None,
        device=audio.device or None,
        block_seconds=audio.block_seconds,
        output_device=options.output_device,
        trailing_silence_s=FILE_TRAILING_SILENCE_S,
        live=live,
        delay_output_s=-1.0 if options.delay_audio else None,
    )
    spec = ModelSpec(
        model.path or None,
        audio.vad_aggressiveness,
        audio.silence_to_rest_seconds,
        model.torch_threads,
        options.log_level,
        analysis_phases=phases_for(options.exact),
        sampling=model.sampling,
        speak_requests=not live or bool(config.api.port and config.api.speak_dirs),
        live_model_path=model.live_model,
    )
    return spec, source


def start_model_process(parts: DaemonParts, options: DaemonOptions) -> ModelProcess:
    """The features+model process, started (it loads its model; `go()` lets it serve)."""
    if parts.watchdog is None:
        raise RuntimeError("the watchdog is made before the model process")
    spec, source = model_process_specs(options)
    process = ModelProcess(spec, source, parts.poses, parts.watchdog, options.config.watchdog.model_stall_seconds)
    process.start()
    return process


def wire_live_speech(parts: DaemonParts, options: DaemonOptions, process: ModelProcess, clock: Clock) -> None:
    """The words (lexicon, say, live words), the control loop's word-laying retargeter and speak
    mode, for the model's skeleton and frame rate (`parts.retargeter` is already made)."""
    words = parts.words = DaemonWords(options.lexicon_path, parts.joint_names, parts.fps)
    parts.retargeter = WordRetargeter(built(parts.retargeter, "retargeter"), words.live, clock.now)
    retarget = make_retargeter(parts.robot, parts.joint_names, parts.mean_pose, parts.dataset_neutral)
    parts.speaker = SpeakMode(
        process.prepare_speech,
        lambda q: retarget.sequence(q)[0],
        parts.fps,
        options.output_device,
        parts.recorder,
        prepare_in_parts=process.prepare_speech_parts,
    )
