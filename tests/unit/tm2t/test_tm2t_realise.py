"""worker.tm2t.realise: model captions (lemmas) -> inflected English, on real outputs of the demo m2t model
(beam 2 and top-k 3 samples on MotionEval-Synth clips, seeds 0..39)."""
import pytest

from worker.tm2t.realise import realise, realise_words

CASES = [
    ('a man can be see sidestep to the left four time',
     'a man can be seen sidestepping to the left four times'),
    ('a man can be see turn to their right',
     'a man can be seen turning to their right'),
    ('a man take four step back',
     'a man takes four steps back'),
    ('a man walk straight forward for four step after that he run straight forward',
     'a man walks straight forward for four steps after that he runs straight forward'),
    ('a man walk straight forward for four step then kneel on the left knee and stand up again',
     'a man walks straight forward for four steps then kneels on the left knee and stands up again'),
    ('a person can be see do a squat',
     'a person can be seen doing a squat'),
    ('a person can be see move straight ahead at a fast pace',
     'a person can be seen moving straight ahead at a fast pace'),
    ('a person can be see move straight ahead at a run',
     'a person can be seen moving straight ahead at a run'),
    ('a person can be see sidestep to the left four time',
     'a person can be seen sidestepping to the left four times'),
    ('a person can be see squat down',
     'a person can be seen squatting down'),
    ('a person can be see turn right',
     'a person can be seen turning right'),
    ('a person clap their hand and then wave with their left hand',
     'a person claps their hands and then waves with their left hand'),
    ('a person do a squat with arm extend forward and then jump forward',
     'a person does a squat with arms extended forward and then jumps forward'),
    ('a person do a squat with their arm stretch out in front and bring them back down',
     'a person does a squat with their arm stretched out in front and brings them back down'),
    ('a person is do a squat with both arm and then jump forward',
     'a person is doing a squat with both arms and then jumps forward'),
    ('a person is make a quarter turn to the left',
     'a person is making a quarter turn to the left'),
    ('a person is run ahead for five step',
     'a person is running ahead for five steps'),
    ('a person jump forward then turn ninety degree to the right',
     'a person jumps forward then turns ninety degrees to the right'),
    ('a person jump up and after that shuffle to the right four time',
     'a person jumps up and after that shuffles to the right four times'),
    ('a person jump up and down and down with both arm up and lower them',
     'a person jumps up and down and down with both arms up and lowers them'),
    ('a person jump up and down three time before bow',
     'a person jumps up and down three times before bowing'),
    ('a person jump up and down with both arm and lower them',
     'a person jumps up and down with both arms and lowers them'),
    ('a person move forward at a fast step after that they turn around to the left',
     'a person moves forward at a fast step after that they turn around to the left'),
    ('a person move forward for seven step then move straight ahead for four step',
     'a person moves forward for seven steps then moves straight ahead for four steps'),
    ('a person move forwards at a run four step',
     'a person moves forwards at a run four steps'),
    ('a person run ahead for four step',
     'a person runs ahead for four steps'),
    ('a person run back for seven step and turn ninety degree to the left',
     'a person runs back for seven steps and turns ninety degrees to the left'),
    ('a person run straight ahead and jump up and down with both arm up and lower them',
     'a person runs straight ahead and jumps up and down with both arms up and lowers them'),
    ('a person sidestep to the left three time and after that take four step forward',
     'a person sidesteps to the left three times and after that takes four steps forward'),
    ('a person sidestep to the right four time and after that walk straight forward',
     'a person sidesteps to the right four times and after that walks straight forward'),
    ('a person spin around to their right before kick with her right leg',
     'a person spins around to their right before kicking with her right leg'),
    ('a person squat down twice and then do a squat with arm stretch out in front',
     'a person squats down twice and then does a squat with arms stretched out in front'),
    ('a person stand still and clap their hand',
     'a person stands still and claps their hands'),
    ('a person take four step forward after that they run forwards',
     'a person takes four steps forward after that they run forwards'),
    ('a person take four step straight forward',
     'a person takes four steps straight forward'),
    ('a person take six step straight forward then raise their right arm forward and lower it and afterwards squat',
     'a person takes six steps straight forward then raises their right arm forward and lowers it and afterwards squats'),
    ('a person turn around to the right and stand still for a moment after that they do a right kick',
     'a person turns around to the right and stands still for a moment after that they do a right kick'),
    ('a person turn right and lower them',
     'a person turns right and lowers them'),
    ('a person walk forward for four time',
     'a person walks forward for four times'),
]



@pytest.mark.parametrize("raw,realised", CASES)
def test_demo_model_outputs_are_realised(raw, realised):
    assert realise(raw) == realised


def test_only_forms_change_never_words_or_order():
    for raw, _ in CASES:
        words = raw.split()
        out = realise_words(words)
        assert len(out) == len(words)
        for a, b in zip(words, out):
            assert b == a or b[:2] == a[:2] or (a, b) in {("foot", "feet"), ("see", "seen")}


def test_issue_examples():
    assert realise("a person walk straight forward for four step") == "a person walks straight forward for four steps"
    assert realise("someone is do three squat") == "someone is doing three squats"


def test_plural_subject_keeps_the_base_form():
    assert realise("they walk forward for two step") == "they walk forward for two steps"
    assert realise("a person jump and then they turn around") == "a person jumps and then they turn around"


def test_numbers_one_and_above_one():
    assert realise("a person take one step") == "a person takes one step"
    assert realise("a person turn ninety degree") == "a person turns ninety degrees"


def test_lexicon_overrides_the_built_in_guess():
    # the corpus tagged "wave" only as a noun: not inflected as the clause's verb
    assert realise("a person wave", pos={"wave": ["NOUN"]}) == "a person wave"
    assert realise("a person wave", pos={"wave": "VERB"}) == "a person waves"


def test_empty_and_word_list_input():
    assert realise("") == ""
    assert realise(["a", "man", "run"]) == "a man runs"


def test_the_describe_batch_returns_both_the_realised_and_the_models_words():
    from worker import model_batches
    from worker.motion.synth.clip import make_clip
    from worker.motion.wire import encode_joints
    from worker.tm2t import registry

    clips = [{"request_id": str(s), "joints": encode_joints(make_clip(s).joints)} for s in range(3)]
    name = registry.default_name("motion2text")
    plain = model_batches.describe(checkpoint=name, clips=clips)["items"]
    real = model_batches.describe(checkpoint=name, clips=clips, realise=True)["items"]
    for p, r in zip(plain, real):
        assert p["caption"] == p["raw_caption"] == r["raw_caption"] and p["realised"] is False
        assert r["caption"] == realise(r["raw_caption"]) and r["realised"] is True
        assert r["captions"] == [realise(c) for c in r["raw_captions"]]
    assert any(r["caption"] != r["raw_caption"] for r in real)
    with pytest.raises(model_batches.RequestError, match="realise"):
        model_batches.describe(checkpoint=name, clips=clips, realise="yes")


def test_the_visitor_demo_answers_realised_captions_with_the_models_words(tmp_path):
    import numpy as np

    from worker import demo_tasks
    from worker.motion.synth.clip import make_clip

    np.save(tmp_path / "clip.npy", make_clip(3).joints)
    out = demo_tasks.describe.run(str(tmp_path / "clip.npy"))
    assert out["beam"] == realise(out["raw_beam"]) and out["beam"] != out["raw_beam"]
    assert out["samples"] == [realise(c) for c in out["raw_samples"]] and len(out["raw_samples"]) == 3
