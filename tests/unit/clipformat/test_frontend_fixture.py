"""frontend/tests/fixtures/ holds a clip written by the Python encoder for the JS decoder's tests."""
import json
from pathlib import Path

import numpy as np

from worker.motion import clip_format
from worker.render.synthetic import walking_figure

FIXTURES = Path(__file__).resolve().parents[3] / "frontend" / "tests" / "fixtures"


def test_js_fixture_is_what_the_encoder_writes():
    data = (FIXTURES / "kit_walk_6.mclip").read_bytes()
    assert data == clip_format.encode(walking_figure("kit", 6, speed=0.5), "kit", 12.5)
    expected = json.loads((FIXTURES / "kit_walk_6.json").read_text())
    decoded = clip_format.decode(data)["joints"].ravel()
    assert np.allclose(decoded, expected["positions"], atol=1e-6)
