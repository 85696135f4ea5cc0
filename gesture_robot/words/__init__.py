"""Gestures that know the words: TTS with word times, transcript alignment, the gesture lexicon,
and lexical gestures laid over the learned motion in the model's skeleton space.

Beside `model` and `retarget` in the flow: it reads a skeleton mapping and the audio helpers,
and only `runtime`, `cli`, `video` and `bench` wire it in.

The two values the command line's help shows live here, in a module that imports nothing, so the
parser reads them without numpy (`tests/test_cli_light.py`).
"""

#: espeak-ng's English, the default voice of every engine-less request (`--say`, `/say`, `say`).
DEFAULT_VOICE = "espeak-ng:en"
#: The longest text one say/speak request takes: about 5 minutes of speech at 150 words a
#: minute and 6 characters a word. A longer text is a programme, not an utterance: split it.
MAX_TEXT_CHARS = 5000
