"""Property-based fuzzing of every parser of user input. Each answers with a valid result or a clear error
(its own error type with a message that says what is wrong) — never another exception. The properties are
the contract, not the grammar, so they stay true when a grammar grows (spaces or semicolons in rankings,
say). Example counts come from the hypothesis profile (tests/conftest.py: bounded in CI)."""
import csv
import io
import json
import zipfile

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st

from backend.raters.providers import ProviderError, _valid_id
from backend.raters.ranking import RankingError, parse_ranking
from backend.raters.submission import clean_events
from backend.results.mturk import ParseResult, parse_batch
from backend.studies.imports.plan import Clip, Problem
from backend.studies.imports.readers import read_motion, read_table, read_zip
from backend.studies.playback_rules import MAX_EVENTS_BYTES, check_full_playback, parse_events
from worker.motion.io import MotionFormatError, load_array

pytestmark = [pytest.mark.django_db]

# Text a person (or a script) might send: ranking-ish characters mixed with anything at all.
RANKINGISH = st.text(alphabet=st.sampled_from(list("0123456789 ,;.-+\t\n")) | st.characters(), max_size=80)
JSONISH = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
                       lambda kids: st.lists(kids, max_size=5) | st.dictionaries(st.text(max_size=10), kids, max_size=5),
                       max_leaves=30)


def _clear(message) -> bool:
    return isinstance(message, str) and len(message.strip()) > 3


# --- rankings -------------------------------------------------------------------------------------------

@given(RANKINGISH, st.integers(1, 10))
def test_ranking_is_a_permutation_or_a_clear_error(text, n):
    try:
        ranked = parse_ranking(text, n)
    except RankingError as exc:
        assert exc.problems and all(_clear(p) for p in exc.problems)
        return
    assert sorted(ranked) == list(range(n))


@given(st.permutations(list(range(6))), st.sampled_from([",", ", ", " , "]))
def test_every_permutation_written_with_commas_is_accepted(order, sep):
    assert parse_ranking(sep.join(map(str, order)), 6) == list(order)


# --- playback events ------------------------------------------------------------------------------------

@given(st.one_of(st.none(), st.text(max_size=300), JSONISH.map(json.dumps),
                 st.dictionaries(st.sampled_from(["touched", "input", "played", "log", "x"]), JSONISH).map(json.dumps)))
def test_playback_events_are_cleaned_never_fatal(raw):
    out = clean_events(raw)
    assert isinstance(out, dict)
    assert len(json.dumps(out)) <= MAX_EVENTS_BYTES
    assert parse_events(raw) is None or isinstance(parse_events(raw), dict)
    problems = check_full_playback(raw, ["main"])
    assert isinstance(problems, list) and all(_clear(p) for p in problems)
    problems = check_full_playback(out, ["0", "1", "2"])
    assert isinstance(problems, list)


# --- external ids ---------------------------------------------------------------------------------------

@given(st.text(max_size=150))
def test_external_ids_are_valid_or_refused_with_a_sentence(value):
    try:
        assert _valid_id(value, "PROLIFIC_PID") == value
    except ProviderError as exc:
        assert _clear(exc.message) and exc.status == 400
        return
    assert 1 <= len(value) <= 100 and value.isascii()


# --- CSV / JSON tables ----------------------------------------------------------------------------------

WANTED = ["item_id", "system", "caption"]
CELL = st.text(max_size=30) | st.sampled_from(["", "000021", "ground_truth", "a person walks", "\ufeff", "\x00"])


@st.composite
def csv_tables(draw):
    header = draw(st.lists(st.sampled_from(WANTED + ["text", "", "item_id "]), min_size=0, max_size=5)
                  | st.just(WANTED))
    rows = draw(st.lists(st.lists(CELL, max_size=len(header) + 2), max_size=12))
    buf = io.StringIO()
    w = csv.writer(buf)
    for row in [header, *rows]:
        w.writerow(row)
    text = buf.getvalue()
    return draw(st.sampled_from(["utf-8", "utf-8-sig", "latin-1", "utf-16"])), text


def _check_table(rows, problems):
    assert all(isinstance(p, Problem) and _clear(p.message) for p in problems)
    for where, values in rows:
        assert isinstance(where, str) and isinstance(values, dict)


@given(csv_tables())
def test_csv_tables_give_rows_or_problems(table):
    encoding, text = table
    try:
        data = text.encode(encoding)
    except UnicodeEncodeError:
        data = text.encode("utf-8", "replace")
    _check_table(*read_table("t.csv", "t.csv", data, WANTED, "captions"))


@given(st.binary(max_size=400))
def test_any_bytes_as_csv_or_json(data):
    _check_table(*read_table("t.csv", "t.csv", data, WANTED, "captions"))
    _check_table(*read_table("t.json", "t.json", data, WANTED, "captions"))


@given(JSONISH | st.lists(st.dictionaries(st.sampled_from(WANTED + ["x"]), JSONISH, max_size=4), max_size=8))
def test_json_tables_give_rows_or_problems(doc):
    _check_table(*read_table("t.json", "t.json", json.dumps(doc).encode(), WANTED, "captions"))


# --- zips and motions -----------------------------------------------------------------------------------

def _npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()


@st.composite
def npy_files(draw):
    """Valid .npy bytes of any shape and dtype, often cut short or with bytes flipped."""
    shape = tuple(draw(st.lists(st.integers(0, 70), min_size=0, max_size=4)))
    assume(int(np.prod(shape)) <= 20_000)
    dtype = draw(st.sampled_from(["<f4", "<f8", ">f4", "<i2", "<u1", "|b1", "<c8", "<U3"]))
    arr = np.zeros(shape, dtype=dtype)
    if arr.dtype.kind == "f" and arr.size:
        arr.flat[draw(st.integers(0, arr.size - 1))] = draw(st.sampled_from([np.nan, np.inf, 1e30, 0.5]))
    data = bytearray(_npy(arr))
    cut = draw(st.none() | st.integers(0, len(data)))
    if cut is not None:
        data = data[:cut]
    for pos in draw(st.lists(st.integers(0, max(0, len(data) - 1)), max_size=3)):
        if data:
            data[pos] ^= 0xFF
    return bytes(data)


MOTION_BYTES = st.binary(max_size=300) | npy_files() | st.sampled_from([b"\x80\x04K\x01.", b"PK\x05\x06" + bytes(18)])


@given(MOTION_BYTES)
def test_motion_uploads_load_or_say_why(data):
    try:
        arr = load_array(data, max_bytes=1 << 20)
    except MotionFormatError as exc:
        assert _clear(exc.problem)
    else:
        assert isinstance(arr, np.ndarray) and arr.dtype != object
    clip, problems = read_motion("m.npy", "m.npy", data)
    assert (clip is None) != (not problems)  # exactly one: a motion, or the reasons there is none
    if clip is not None:
        assert isinstance(clip, Clip) and clip.joints.ndim == 3 and np.isfinite(clip.joints).all()
    assert all(_clear(p.message) for p in problems)


@st.composite
def zips(draw):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for _ in range(draw(st.integers(0, 4))):
            name = draw(st.sampled_from(["a.npy", "b__sys.npy", "t.csv", "t.json", "x.txt", "in.zip", "dir/a.npy",
                                         ".hidden", "__MACOSX/a.npy"]))
            try:
                zf.writestr(name, draw(MOTION_BYTES | st.binary(max_size=100)))
            except (ValueError, UserWarning):
                pass
    data = bytearray(buf.getvalue())
    cut = draw(st.none() | st.integers(0, len(data)))
    return bytes(data if cut is None else data[:cut])


@given(zips() | st.binary(max_size=200), st.booleans())
def test_zips_give_members_or_problems(data, caption):
    motions, tables, problems = read_zip("up.zip", data, caption)
    assert all(_clear(p.message) for p in problems)
    for m in motions + tables:
        assert isinstance(m.data, bytes) and m.name


# --- MTurk batches --------------------------------------------------------------------------------------

MTURK_COLUMNS = ["HITId", "AssignmentId", "WorkerId", "AssignmentStatus", "WorkTimeInSeconds", "AcceptTime",
                 "SubmitTime", "Input.item_id", "Input.system_1", "Input.system_2", "Input.system_3",
                 "Answer.ranking", "Answer.rank_1", "Answer.rank_2", "RequesterFeedback", "Other"]
MTURK_CELL = CELL | st.sampled_from(["Approved", "Rejected", "Submitted", "1,2,3", "3,1", "1;2;3", "2 1 3", "0",
                                     "Tue Mar 08 02:11:36 PST 2022", "2022-03-08T02:11:36Z", "-5", "1e9", "GT"])


@st.composite
def mturk_batches(draw):
    header = draw(st.lists(st.sampled_from(MTURK_COLUMNS), min_size=1, max_size=12, unique=True)
                  | st.just(MTURK_COLUMNS[:12]))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    for row in draw(st.lists(st.lists(MTURK_CELL, min_size=len(header), max_size=len(header) + 1), max_size=8)):
        w.writerow(row)
    return buf.getvalue()


@given(mturk_batches() | st.text(max_size=200) | st.binary(max_size=200))
@example(b"\x80")   # found by this fuzzer: a non-UTF-8 file escaped as UnicodeDecodeError
@example("\r0")     # found by this fuzzer (fuzz profile): a bare carriage return escaped as csv.Error
def test_mturk_batches_give_rows_or_errors(batch):
    try:
        res = parse_batch(batch)
    except UnicodeDecodeError:
        pytest.fail("parse_batch let a decoding error escape: it must report a file error")
    assert isinstance(res, ParseResult)
    assert all(_clear(e) for e in res.errors + res.file_errors)
    for row in res.rows:
        n = len(row.systems)
        assert n >= 2 and len(set(row.ranking)) == len(row.ranking) and all(0 <= k < n for k in row.ranking)
