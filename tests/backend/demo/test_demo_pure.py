"""The demo's pure parts: prompt cleaning, upload parsing, token ranking and the usage plot, request keys."""
import io

import numpy as np
import pytest
from django.core.files.uploadedfile import SimpleUploadedFile

from backend.demo.fairuse import Refused, clean_prompt
from backend.demo.jobs import request_key
from backend.demo.tokens import ranked, usage_svg
from backend.demo.uploads import UploadError, motion_from_upload
from worker.motion.bvh import joints_to_bvh
from worker.motion.features import joints_to_features
from worker.render.synthetic import walking_figure


def test_prompt_whitespace_and_truncation():
    assert clean_prompt("  a   person\n walks ", 300).text == "a person walks"
    p = clean_prompt("walk " * 100, 30)
    assert p.text == "walk walk walk walk walk walk" and len(p.text) <= 30
    assert p.notices == ["Your prompt has 499 characters; only the first 29 were used (the demo takes at most 30)."]
    assert clean_prompt("x" * 50, 10).text == "x" * 10  # one long word: cut inside it
    for bad in ("", "   \n", None, 3):
        with pytest.raises(Refused) as err:
            clean_prompt(bad, 10)
        assert err.value.status == 400


def test_request_key_is_canonical():
    assert request_key("generate", {"a": 1, "b": [2]}) == request_key("generate", {"b": [2], "a": 1})
    assert request_key("generate", {"a": 1}) != request_key("describe", {"a": 1})


def _npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def test_uploads_of_joints_features_and_bvh():
    joints = walking_figure("humanml3d", 30, speed=0.5)
    got = motion_from_upload(SimpleUploadedFile("a.npy", _npy(joints)), 10 ** 6)
    assert got.shape == (30, 22, 3)
    feats = joints_to_features(joints)
    assert motion_from_upload(SimpleUploadedFile("f.npy", _npy(feats)), 10 ** 6).shape == (29, 22, 3)
    assert motion_from_upload(SimpleUploadedFile("w.bvh", joints_to_bvh(joints).encode()), 10 ** 6).shape == (30, 22, 3)


@pytest.mark.parametrize("name,data,message", [
    ("big.npy", b"\x93NUMPY" + b"0" * 100, "the demo takes files up to 50 bytes"),
    ("t.npy", b"hello", "not a NumPy .npy/.npz file"),
    ("kit.npy", _npy(walking_figure("kit", 20)), "the demo models describe HumanML3D motions"),
    ("nan.npy", _npy(np.full((10, 22, 3), np.nan, np.float32)), "NaN"),
    ("img.bvh", b"\x89PNG\r\n", "not a text file"),
    ("x.bvh", b"hello world", "not a BVH file"),
])
def test_bad_uploads_name_the_problem(name, data, message):
    with pytest.raises(UploadError, match=message):
        motion_from_upload(SimpleUploadedFile(name, data), 50 if name == "big.npy" else 10 ** 6)


def test_token_ranking_and_plot():
    r = ranked([0, 5, 5, 10])
    assert [t["code"] for t in r] == [3, 1, 2, 0] and r[0]["share"] == 50.0 and r[-1]["rank"] == 4
    svg = usage_svg([0, 5, 5, 10])
    assert svg.count("<rect") == 3 and "1 of 4 unused" in svg
