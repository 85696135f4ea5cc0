"""Words: TTS word times from the engines, transcript alignment, the gesture lexicon and its
validation, the planner's rules, the skeleton-space overlay, live words, and bad input."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from config_helpers import refused_in_one_line

from gesture_robot.errors import ConfigError
from gesture_robot.retarget.mapping import find_mapping
from gesture_robot.words.lexicon import DEFAULT_LEXICON, load_lexicon
from gesture_robot.words.overlay import LiveWordGestures, SkeletonGestures, key_value
from gesture_robot.words.schedule import is_emphasised, late_hits, plan_gestures
from gesture_robot.words.timed_words import MAX_TEXT_CHARS, TimedWord, check_text, check_words, read_words_json

needs_festival = pytest.mark.skipif(shutil.which("festival") is None, reason="festival not installed")
SENTENCE = "Hello, I am glad you came. No, this is not it."


@pytest.fixture(scope="module")
def espeak_utterance():
    from gesture_robot.words.tts import synthesize

    return synthesize(SENTENCE)


def words(*spec: tuple[str, float]) -> list[TimedWord]:
    return [TimedWord(w, t, t + 0.2) for w, t in spec]


# ---- TTS ----
def test_espeak_reports_every_word_of_the_text_in_order_inside_the_audio(espeak_utterance):
    u = espeak_utterance
    assert [w.key for w in u.words] == ["hello", "i", "am", "glad", "you", "came", "no", "this", "is", "not", "it"]
    starts = [w.start_s for w in u.words]
    assert starts == sorted(starts) and starts[-1] < u.duration_s
    assert u.word_times_from == "engine" and u.sample_rate == 22050
    # The pause after "came." lies between the two words (espeak-ng's clause boundary).
    assert u.words[6].start_s - u.words[5].start_s > 0.3


@needs_festival
def test_festival_gives_its_utterance_word_times():
    from gesture_robot.words.tts import synthesize

    u = synthesize("No, not this one.", "festival")
    assert [w.key for w in u.words] == ["no", "not", "this", "one"]
    assert all(0 <= w.start_s <= w.end_s <= u.duration_s + 1e-3 for w in u.words)


@pytest.mark.parametrize("voice, fix", [("klingon", "use one of espeak-ng"), ("espeak-ng:zz-qq", "espeak-ng --voices")])
def test_an_unknown_voice_is_a_one_line_error(voice, fix):
    from gesture_robot.words.tts import check_voice

    with pytest.raises(ConfigError, match=fix) as info:
        check_voice(voice)
    assert "\n" not in str(info.value)


@pytest.mark.skipif(shutil.which("flite") is None or shutil.which("festival") is None, reason="flite/festival missing")
@pytest.mark.parametrize(
    "voice, problem",
    [("flite:zzz", "flite has no voice 'zzz'; use one of"), ("festival:zzz", "festival has no voice 'zzz'")],
)
def test_an_unknown_voice_of_an_external_engine_is_refused_not_replaced(voice, problem):
    from gesture_robot.words.tts import synthesize

    with pytest.raises(ConfigError, match=problem):
        synthesize("No.", voice)


# ---- alignment ----
@needs_festival
def test_alignment_with_another_voice_finds_its_engine_word_times_within_60_ms_median():
    from gesture_robot.words.align import align_words
    from gesture_robot.words.tts import synthesize

    text = "First we take the big box, and then we put it over there. Do you see?"
    other = synthesize(text, "festival")
    aligned = align_words(other.samples, other.sample_rate, text)
    errors = [abs(a.start_s - b.start_s) for a, b in zip(aligned.words, other.words, strict=True)]
    assert aligned.matches
    assert np.median(errors) <= 0.060, errors


@needs_festival
def test_a_transcript_of_another_sentence_is_said_not_to_match(caplog):
    from gesture_robot.words.plan import words_for_recording
    from gesture_robot.words.tts import synthesize

    u = synthesize(SENTENCE, "festival")
    result = words_for_recording(
        u.samples, u.sample_rate, "The weather today is rather cold and windy outside.", "speech.wav"
    )
    assert result.words == () and "does not match speech.wav" in result.reason
    assert "gesturing to the audio only" in caplog.text


def test_a_real_recording_aligns_with_its_transcript():
    """alsa-utils' channel names (a human voice): "Front Center" starts where the voice starts."""
    from gesture_robot.audio import load_audio
    from gesture_robot.words.align import align_words

    path = Path("/usr/share/sounds/alsa/Front_Center.wav")
    if not path.exists():
        pytest.skip("alsa-utils' sounds are not installed")
    samples, rate = load_audio(path)
    aligned = align_words(samples, rate, "front center")
    voiced = np.flatnonzero(np.abs(samples) > 0.05 * np.abs(samples).max())[0] / rate
    assert aligned.matches and [w.key for w in aligned.words] == ["front", "center"]
    assert abs(aligned.words[0].start_s - voiced) < 0.06
    assert aligned.words[1].start_s > aligned.words[0].start_s + 0.2


# ---- lexicon ----
def test_the_shipped_lexicon_covers_the_required_classes_each_with_its_source():
    lexicon = load_lexicon()
    needed = {
        "self_reference",
        "addressee",
        "deixis_near",
        "deixis_far",
        "negation",
        "affirmation",
        "size_big",
        "size_small",
        "totality",
        "nothing",
        "enumeration",
        "question",
        "emphasis",
    }
    assert needed <= set(lexicon.classes)
    assert all(c.source.strip() for c in lexicon.classes.values())
    assert all(
        g.source.strip() and g.type in ("deictic", "iconic", "metaphoric", "beat", "emblem")
        for g in lexicon.gestures.values()
    )
    assert lexicon.gestures[lexicon.classes["negation"].gesture].late_ok
    assert not lexicon.gestures[lexicon.classes["self_reference"].gesture].late_ok


def test_a_user_lexicon_extends_or_replaces_the_shipped_one(tmp_path):
    extend = tmp_path / "extend.toml"
    extend.write_text('[classes.robot]\nwords = ["robot"]\ngesture = "hand_to_chest"\npriority = 2\nsource = "lab"\n')
    extended = load_lexicon(extend)
    assert "robot" in extended.classes and "negation" in extended.classes
    replace = tmp_path / "replace.toml"
    replace.write_text(
        'mode = "replace"\n'
        + (DEFAULT_LEXICON.read_text().split("# ---- word classes ----")[0])
        + '[classes.only_no]\nwords = ["no"]\ngesture = "head_shake"\nsource = "lab"\n'
    )
    assert set(load_lexicon(replace).classes) == {"only_no"}


@pytest.mark.parametrize(
    "text, key, fix",
    [
        ('[classes.x]\nwords = ["x"]\ngesture = "wave"\nsource = "s"\n', "classes.x.gesture", "add [gestures.wave]"),
        ('[classes.x]\nwords = ["x"]\ngesture = "nod"\n', "classes.x.source", "say where"),
        (
            (
                '[gestures.g]\ntype = "deictic"\nsource = "s"\nright_hand = {anchor = "knee", forward = 0.1}\n'
                'envelope = [[-0.2, 0.0], [0.0, 1.0], [0.4, 0.0]]\n'
            ),
            "gestures.g.right_hand.anchor",
            "use one of",
        ),
        (
            '[gestures.g]\ntype = "deictic"\nsource = "s"\nhead_yaw_deg = [[0.0, 10.0], [0.5, 0.0]]\n',
            "gestures.g.head_yaw_deg",
            "add a first and a last key",
        ),
        ('[gestures.g]\ntype = "dance"\nsource = "s"\n', "gestures.g.type", "use one of"),
        ('[rules]\nconflict = "random"\n', "rules.conflict", "use one of"),
        ('colour = "red"\n', "colour", "use version"),
    ],
)
def test_a_bad_user_lexicon_is_one_line_naming_the_file_key_and_fix(tmp_path, text, key, fix):
    message = str(refused_in_one_line(load_lexicon, tmp_path / "mine.toml", text))
    assert "mine.toml" in message and f"'{key}'" in message and fix in message


def test_a_lexicon_that_is_not_utf8_says_so(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('[classes.x]\nwords = ["caf\xe9"]\n'.encode("latin-1"))
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_lexicon(path)


# ---- planning ----
def test_each_class_finds_its_words_phrases_questions_and_emphasis():
    lexicon = load_lexicon()
    said = words(
        ("I", 0.5),
        ("said", 1.5),
        ("and", 3.0),
        ("then", 3.2),
        ("you", 5.0),
        ("came", 6.5),
        ("REALLY", 8.0),
        ("yes", 10.0),
        ("see", 12.0),
    )
    hits = plan_gestures(said, lexicon, "I said and then you came REALLY yes, see?")
    assert [(h.word_class, h.word) for h in hits] == [
        ("self_reference", "I"),
        ("enumeration", "and"),
        ("addressee", "you"),
        ("emphasis", "REALLY"),
        ("affirmation", "yes"),
        ("question", "see"),
    ]
    assert is_emphasised("*this*") and not is_emphasised("I") and not is_emphasised("Hello")


def test_close_gestures_on_one_part_are_resolved_by_the_lexicons_rule(tmp_path):
    said = words(("my", 1.0), ("you", 1.3))  # both right-arm gestures, 0.3 s apart
    by_priority = plan_gestures(said, load_lexicon(), "my you")
    assert [h.word for h in by_priority] == ["my"]  # equal priority (3): the earlier
    rule = tmp_path / "rule.toml"
    rule.write_text(
        '[classes.addressee]\nwords = ["you"]\ngesture = "open_hand_to_listener"\npriority = 9\nsource = "lab"\n'
    )
    assert [h.word for h in plan_gestures(said, load_lexicon(rule), "my you")] == ["you"]
    rule.write_text(rule.read_text() + '[rules]\nconflict = "earlier"\n')
    assert [h.word for h in plan_gestures(said, load_lexicon(rule), "my you")] == ["my"]


def test_gestures_on_different_parts_play_together():
    hits = plan_gestures(words(("no", 1.0), ("I", 1.1)), load_lexicon(), "no I")
    assert {h.gesture.name for h in hits} == {"head_shake", "hand_to_chest"}


def test_late_words_keep_only_gestures_that_can_be_made_late_started_now():
    lexicon = load_lexicon()
    hits = plan_gestures(words(("no", 1.0), ("I", 1.05)), lexicon, "no I")
    kept = late_hits(hits, now_s=1.5)
    assert [h.gesture.name for h in kept] == ["head_shake"]
    assert kept[0].start_s == pytest.approx(1.5)  # its preparation starts now, not in the past


# ---- overlay ----
def test_keys_are_reached_at_their_times_and_zero_outside():
    keys = ((-0.4, 0.0), (0.0, 1.0), (0.3, 1.0), (0.8, 0.0))
    values = key_value(keys, np.array([-1.0, -0.4, -0.2, 0.0, 0.15, 0.3, 0.8, 1.0]))
    assert values.tolist() == pytest.approx([0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 0.0, 0.0])


def _poses(model, seconds: float = 3.0) -> np.ndarray:
    t = np.arange(int(16000 * seconds)) / 16000
    voice = (0.3 * np.sin(2 * np.pi * 140 * t) * (0.6 + 0.4 * np.sin(2 * np.pi * 3 * t))).astype(np.float32)
    return model.generate(voice, 16000)


def test_a_hand_to_chest_reaches_the_chest_at_the_apex_and_leaves_the_other_joints_alone(default_model):
    poses = _poses(default_model)
    lexicon = load_lexicon()
    hits = plan_gestures(words(("I", 1.5)), lexicon, "I")
    skeleton = SkeletonGestures(find_mapping(default_model.joint_names))
    laid = skeleton.apply(poses, default_model.fps, hits)
    names = list(default_model.joint_names)
    apex = round(hits[0].apex_s * default_model.fps)
    wrist, chest = laid[apex, names.index("RightHand")], laid[apex, names.index("Spine3")]
    arm = np.linalg.norm(
        poses[apex, names.index("RightArm")] - poses[apex, names.index("RightForeArm")]
    ) + np.linalg.norm(poses[apex, names.index("RightForeArm")] - poses[apex, names.index("RightHand")])
    assert np.linalg.norm(wrist - chest) < 0.45 * arm  # at the chest (target 0.32 arm lengths in front)
    moved = np.abs(laid - poses).max(axis=(0, 2)) > 1e-6
    assert {n for n, m in zip(names, moved) if m} <= {n for n in names if n.startswith("Right")} - {
        "RightShoulder",
        "RightArm",
    }
    outside = [k for k in range(poses.shape[0]) if not hits[0].start_s <= k / default_model.fps <= hits[0].end_s]
    assert np.array_equal(laid[outside], poses[outside])  # the learned motion outside the gesture


def test_a_head_shake_turns_the_robot_head_both_ways_and_nothing_else(default_model):
    from gesture_robot.description import load_robot
    from gesture_robot.retarget import Retargeter

    poses = _poses(default_model)
    hits = plan_gestures(words(("no", 1.0)), load_lexicon(), "no")
    laid = SkeletonGestures(find_mapping(default_model.joint_names)).apply(poses, default_model.fps, hits)
    robot = load_robot("nao_sim")
    plain = Retargeter.for_skeleton(robot, default_model.joint_names).sequence(poses)[0]
    shaken = Retargeter.for_skeleton(robot, default_model.joint_names).sequence(laid)[0]
    yaw = shaken[:, robot.joint_names.index("HeadYaw")] - plain[:, robot.joint_names.index("HeadYaw")]
    assert yaw.max() > math.radians(10) and yaw.min() < -math.radians(10)
    others = [i for i, n in enumerate(robot.joint_names) if not n.startswith("Head")]
    assert np.abs(shaken[:, others] - plain[:, others]).max() < 1e-9


def test_live_words_lay_their_gestures_at_their_time_and_drop_late_strokes(default_model):
    skeleton = SkeletonGestures(find_mapping(default_model.joint_names))
    live = LiveWordGestures(load_lexicon(), skeleton)
    pose = _poses(default_model, 1.0)[5]
    assert live.add(words(("I", 10.0)), now_s=9.0) == {"words": 1, "gestures": 1}  # ahead: a stroke
    assert live.add(words(("you", 4.0)), now_s=9.0) == {"words": 1, "gestures": 0}  # late: no stroke
    assert live.add(words(("no", 8.5)), now_s=9.0) == {"words": 1, "gestures": 1}  # late: a head shake, now
    hand = default_model.joint_names.index("RightHand")
    assert np.abs(live.frame(pose, 10.0 - 0.1)[hand] - pose[hand]).max() > 1.0  # the apex (cm)
    assert np.array_equal(live.frame(pose, 20.0), pose)


# ---- bad input ----
@pytest.mark.parametrize(
    "raw, problem",
    [
        ("", "is empty"),
        ("  \n ", "is empty"),
        ("?!...", "has no words"),
        ("x" * (MAX_TEXT_CHARS + 1), "more than"),
        (b"caf\xe9", "not UTF-8"),
        (42, "must be a string"),
    ],
)
def test_bad_text_is_a_one_line_error(raw, problem):
    with pytest.raises(ConfigError, match=problem) as info:
        check_text(raw, "/say text")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "raw, problem",
    [
        (
            [{"word": "no", "start_s": 2.0, "end_s": 2.2}, {"word": "yes", "start_s": 1.0, "end_s": 1.2}],
            "before the previous",
        ),
        ([{"word": "no", "start_s": 2.0, "end_s": 1.0}], "before its start_s"),
        ([{"word": "no", "start_s": float("nan"), "end_s": 1.0}], "finite number"),
        ([{"word": "no", "start_s": True, "end_s": 1.0}], "finite number"),
        ([{"word": "", "start_s": 1.0, "end_s": 1.0}], "non-empty string"),
        ([{"word": "no", "start_s": 1.0, "end_s": 1.1, "colour": 3}], "must be {word"),
        ([], "non-empty list"),
    ],
)
def test_bad_timed_words_are_one_line_errors(raw, problem):
    with pytest.raises(ConfigError, match=problem) as info:
        check_words(raw, "/words")
    assert "\n" not in str(info.value)


def test_words_in_the_past_are_refused_with_the_clock_to_use():
    with pytest.raises(ConfigError, match="in the past.*time.monotonic"):
        check_words([{"word": "no", "start_s": 1.0, "end_s": 1.2}], "/words", not_before_s=50.0)


def test_a_json_of_timed_words_is_taken_as_is(tmp_path):
    path = tmp_path / "words.json"
    path.write_text('[{"word": "No", "start_s": 0.5, "end_s": 0.7}, {"word": "you", "start_s": 1.0, "end_s": 1.2}]')
    assert read_words_json(path) == [TimedWord("No", 0.5, 0.7), TimedWord("you", 1.0, 1.2)]
    path.write_bytes(b"\xff\xfe[")
    with pytest.raises(ConfigError, match="words.json"):
        read_words_json(path)


def test_a_word_the_voice_stresses_gets_the_emphasis_beat():
    from gesture_robot.words.schedule import stressed_words

    rate = 16000
    said = words(("the", 0.0), ("dog", 0.3), ("ran", 0.6), ("away", 0.9), ("fast", 1.2))
    t = np.arange(int(1.5 * rate)) / rate
    samples = (0.05 * np.sin(2 * np.pi * 150 * t)).astype(np.float32)
    samples[int(0.6 * rate) : int(0.8 * rate)] *= 4.0  # "ran", 12 dB louder
    assert stressed_words(said, samples, rate) == {2}
    hits = plan_gestures(said, load_lexicon(), "the dog ran away fast", stressed_words(said, samples, rate))
    assert [(h.word, h.gesture.name) for h in hits] == [("ran", "strong_beat")]
