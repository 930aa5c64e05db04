"""Parsing legacy MTurk batch-result CSVs: accepted layouts and row-level errors."""
from datetime import UTC

from backend.results.mturk import parse_batch, parse_time

HEAD = "HITId,AssignmentId,WorkerId,AssignmentStatus,WorkTimeInSeconds,AcceptTime,SubmitTime,Input.item_id,Input.system_1,Input.system_2,Input.system_3,Answer.ranking"


def _csv(*rows, head=HEAD):
    return (head + "\n" + "\n".join(rows) + "\n").encode()


def test_good_file():
    res = parse_batch(_csv(
        'H1,A1,W1,Approved,45,Tue Mar 08 02:11:36 PST 2022,Tue Mar 08 02:12:21 PST 2022,M1,GT,TM2T,Seq,"2,1,3"',
        "H1,A2,W2,Submitted,30,,,M1,TM2T,GT,Seq,3 1",
        "H2,A3,W1,Rejected,10,,,M2,GT,TM2T,Seq,\"1,2,3\""))
    assert res.ok, res.errors
    r = res.rows[0]
    assert r.ranking == [1, 0, 2] and r.systems == ["GT", "TM2T", "Seq"] and r.status == "accepted"
    assert r.accept_time.utcoffset().total_seconds() == -8 * 3600
    assert res.rows[1].ranking == [2, 0] and res.n_partial == 1
    assert res.rows[2].status == "rejected_by_researcher"


def test_missing_columns_are_named():
    res = parse_batch(b"HITId,WorkerId\nH1,W1\n")
    assert not res.ok
    msg = res.file_errors[0]
    assert "AssignmentId" in msg and "Input.item_id" in msg and "Answer.ranking" in msg and "Input.system_1" in msg


def test_row_level_errors_say_what_is_wrong():
    res = parse_batch(_csv(
        'H1,A1,W1,Approved,45,,,M1,GT,TM2T,Seq,"1,1,2"',
        'H1,A2,W2,Approved,45,,,M1,GT,TM2T,Seq,"1,2,9"',
        'H1,A3,W3,Maybe,45,,,M1,GT,TM2T,Seq,"1,2,3"',
        'H1,A4,W4,Approved,abc,,,M1,GT,TM2T,Seq,"1,2,3"',
        'H1,A5,W5,Approved,45,yesterday,,M1,GT,TM2T,Seq,"1,2,3"',
        'H1,A6,W6,Approved,45,,,M1,GT,GT,Seq,"1,2,3"',
        'H1,A7,W7,Approved,45,,,M1,GT,TM2T,Seq,',
        'H1,A8,W8,Approved,45,,,M1,GT,TM2T,Seq,"1,2,3"',
        'H1,A8,W9,Approved,45,,,M2,GT,TM2T,Seq,"1,2,3"',
        'H1,A10,W8,Approved,45,,,M1,GT,TM2T,Seq,"3,2,1"',
        'H1,A11,W11,Approved,45,,,M1,GT,TM2T,Seq,"x,2"'))
    errs = res.errors
    assert len(res.rows) == 1 and res.rows[0].assignment_id == "A8"
    assert errs[0].startswith("row 1 (AssignmentId A1)") and "lists 1 twice" in errs[0]
    assert "refers to position 9, but positions run 1–3 for the 3 candidates shown (1-based: row 3" in errs[1]
    assert "AssignmentStatus 'Maybe'" in errs[2]
    assert "WorkTimeInSeconds 'abc'" in errs[3]
    assert "AcceptTime 'yesterday'" in errs[4]
    assert "shown twice" in errs[5]
    assert "Answer.ranking is empty" in errs[6]
    assert "AssignmentId appears again (first in row 8)" in errs[7]
    assert "worker W8 already ranked item 'M1' in row 8" in errs[8]
    assert "'x' is not a position number" in errs[9]


def test_rank_columns_layout_and_fewer_candidates_in_some_hits():
    head = "HITId,AssignmentId,WorkerId,AssignmentStatus,Input.item_id,Input.system_1,Input.system_2,Input.system_3,Answer.rank_1,Answer.rank_2,Answer.rank_3"
    res = parse_batch(_csv("H1,A1,W1,Approved,M1,GT,TM2T,Seq,2,3,1", "H2,A2,W1,Approved,M2,GT,TM2T,,1,2,", head=head))
    assert res.ok, res.errors
    assert res.rows[0].ranking == [2, 0, 1]
    assert res.rows[1].systems == ["GT", "TM2T"] and res.rows[1].ranking == [0, 1]


def test_custom_column_names_and_bom():
    head = "HITId,AssignmentId,WorkerId,AssignmentStatus,Input.clip,Input.system_1,Input.system_2,Answer.order"
    res = parse_batch("\ufeff" + head + "\nH,A,W,Approved,C1,X,Y,\"2,1\"\n", item_column="Input.clip", ranking_column="Answer.order")
    assert res.ok and res.rows[0].item_id == "C1" and res.rows[0].ranking == [1, 0]


def test_empty_files():
    assert parse_batch(b"").file_errors
    assert "no rows" in parse_batch(_csv()).file_errors[0]


def test_parse_time_formats():
    assert parse_time("Tue Mar 08 02:11:36 PDT 2022").utcoffset().total_seconds() == -7 * 3600
    assert parse_time("2022-03-08T10:11:36Z").tzinfo is not None
    assert parse_time("2022-03-08 10:11:36").tzinfo == UTC
    assert parse_time("") is None
