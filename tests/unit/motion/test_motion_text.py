import os
import pickle

import numpy as np
import pytest

from worker.motion.dataset import text_tensors
from worker.motion.io import MotionFormatError
from worker.motion.text import (
    POS_ENUMERATOR,
    UnsafePickleError,
    WordVectorizer,
    process_text,
    safe_unpickle,
    tokenize,
    tokenize_batch,
    write_glove_dir,
)

WORDS = ["sos", "eos", "unk", "a", "man", "walk", "left", "forward", "slowly", "chair", "person", "turn"]


@pytest.fixture()
def glove(tmp_path):
    vecs = np.arange(len(WORDS) * 300, dtype=np.float32).reshape(len(WORDS), 300)
    return write_glove_dir(tmp_path / "glove", WORDS, vecs), vecs


def test_official_tokenisation():
    assert tokenize("A man kicks something with his left leg.") == [
        "A/DET", "man/NOUN", "kick/VERB", "something/PRON", "with/ADP", "his/PRON", "left/ADJ", "leg/NOUN"]
    # '-' removed (words joined), punctuation and numbers-with-symbols dropped
    words, pos = process_text("someone jumps up-and-down 2x, twice!")
    assert "upanddown" in words and "2x" not in words and "," not in words and words[-1] == "twice"
    assert len(words) == len(pos)
    # NOUN/VERB lemmatised, but never the word "left"
    assert tokenize("he turns left")[1] == "turn/VERB" and tokenize("he turns left")[-1].startswith("left/")
    assert tokenize("The person walks", lowercase=True)[0] == "the/DET"
    assert tokenize_batch(["a man walks", "a person turns"]) == [tokenize("a man walks"), tokenize("a person turns")]


def test_vectorizer_pos_vip_oov(glove):
    d, vecs = glove
    wv = WordVectorizer(d)
    assert len(wv) == len(WORDS) and wv.pad_id == len(WORDS)
    v, oh = wv["man/NOUN"]
    np.testing.assert_array_equal(v, vecs[4])
    assert oh.shape == (15,) and oh[POS_ENUMERATOR["NOUN"]] == 1 and oh.sum() == 1
    assert wv["walk/VERB"][1][POS_ENUMERATOR["Act_VIP"]] == 1
    assert wv["left/ADJ"][1][POS_ENUMERATOR["Loc_VIP"]] == 1
    assert wv["forward/ADV"][1][POS_ENUMERATOR["Loc_VIP"]] == 1
    assert wv["slowly/ADV"][1][POS_ENUMERATOR["Desc_VIP"]] == 1
    assert wv["chair/NOUN"][1][POS_ENUMERATOR["Obj_VIP"]] == 1
    assert wv["a/CCONJ"][1][POS_ENUMERATOR["OTHER"]] == 1  # POS outside the enumerator -> OTHER
    v, oh = wv["zebra/NOUN"]  # OOV -> unk vector + OTHER
    np.testing.assert_array_equal(v, vecs[2])
    assert oh[POS_ENUMERATOR["OTHER"]] == 1
    assert wv.word_id("zebra/NOUN") == 2 and wv.word_id("man/NOUN") == 4 and wv.itos(wv.pad_id) == "pad"
    tt = text_tensors(["a/DET", "man/NOUN", "walk/VERB"], wv)
    assert tt["word_embs"].shape == (22, 300) and tt["pos_ohot"].shape == (22, 15)
    assert list(tt["word_ids"][:6]) == [0, 3, 4, 5, 1, len(WORDS)]
    np.testing.assert_array_equal(tt["word_embs"][10], vecs[2])  # padding uses the unk vector


class _Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


def test_malicious_pickle_refused(glove, tmp_path):
    d, _ = glove
    (d / "our_vab_idx.pkl").write_bytes(pickle.dumps(_Evil()))
    with pytest.raises(UnsafePickleError, match=r"our_vab_idx\.pkl: refused to load: the pickle asks for "
                                                r"(posix|os|nt)\.system"):
        WordVectorizer(d)
    with pytest.raises(UnsafePickleError):
        safe_unpickle(pickle.dumps(np.int64(3)))
    assert safe_unpickle(pickle.dumps({"a": [1, 2.5, "x"], "s": {1, 2}}, protocol=0)) == {"a": [1, 2.5, "x"],
                                                                                        "s": {1, 2}}
    with pytest.raises(MotionFormatError, match="not a readable pickle"):
        safe_unpickle(b"garbage")


def test_vectorizer_bad_layouts(glove):
    d, vecs = glove
    (d / "our_vab_words.pkl").write_bytes(pickle.dumps({"not": "a list"}))
    with pytest.raises(MotionFormatError, match="list of words"):
        WordVectorizer(d)
    write_glove_dir(d, WORDS, vecs)
    (d / "our_vab_idx.pkl").write_bytes(pickle.dumps({w: i + 100 for i, w in enumerate(WORDS)}))
    with pytest.raises(MotionFormatError, match="outside"):
        WordVectorizer(d)
    (d / "our_vab_data.npy").unlink()
    with pytest.raises(MotionFormatError, match="not found"):
        WordVectorizer(d)
    with pytest.raises(ValueError, match="unk"):
        write_glove_dir(d, ["a", "b"], np.zeros((2, 300)))
    with pytest.raises(ValueError, match="unique"):
        write_glove_dir(d, ["unk", "unk"], np.zeros((2, 300)))
    with pytest.raises(ValueError, match="shape"):
        write_glove_dir(d, ["unk", "a"], np.zeros((3, 300)))
