"""import_mturk_batch on a realistic batch file: MTurk's full column set, every field quoted, CRLF line ends,
PST timestamps, a comment with a quote and a line break (tests/backend/results/data/mturk_batch_full.csv).
The study's own rules apply to the legacy work; nothing in the file is dropped without notice."""
import csv
import io
from io import StringIO
from pathlib import Path

import pytest
from django.core.management import CommandError, call_command

from backend.raters.models import Task
from backend.studies.models import Study, System

pytestmark = pytest.mark.django_db
FULL = Path(__file__).parent / "data" / "mturk_batch_full.csv"


def rows_of(data: bytes) -> tuple[list[str], list[dict]]:
    reader = csv.DictReader(io.StringIO(data.decode("utf-8"), newline=""))
    return reader.fieldnames, list(reader)


def write(tmp_path, rows, header, name="batch.csv") -> str:
    """Write rows the way MTurk does: every field quoted, CRLF."""
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=header, quoting=csv.QUOTE_ALL, lineterminator="\r\n")
    w.writeheader()
    w.writerows(rows)
    path = tmp_path / name
    path.write_bytes(buf.getvalue().encode("utf-8"))
    return str(path)


def run(*args, **kw):
    out, err = StringIO(), StringIO()
    call_command("import_mturk_batch", *args, stdout=out, stderr=err, **kw)
    return out.getvalue(), err.getvalue()


@pytest.fixture
def study(researcher):
    return Study.objects.create(slug="legacy", title="Legacy AMT study", owner=researcher, min_seconds=20,
                                provider=Study.Provider.MTURK_LEGACY, status=Study.Status.CLOSED)


def task(aid) -> Task:
    return Task.objects.get(events__mturk__assignment_id=aid)


def test_the_fixture_is_what_mturk_writes():
    data = FULL.read_bytes()
    assert data.count(b"\r\n") >= 7 and data.startswith(b'"HITId","HITTypeId","Title"')
    header, rows = rows_of(data)
    assert len(header) == 40 and "AssignmentDurationInSeconds" in header and "Answer.comments" in header
    assert "PST 2022" in rows[0]["AcceptTime"] and "\n" in rows[3]["Answer.comments"]


def test_the_studys_20_second_rule_applies(study):
    out, _ = run(str(FULL), "--study", "legacy")
    assert task("3A1EXAMPLEASG0001").status == "accepted"
    fast = task("3A1EXAMPLEASG0002")  # Approved on MTurk after 12 s
    assert fast.status == "rejected_too_fast" and "worked 12 s on MTurk (Approved); the study needs 20 s" in fast.status_reason
    assert task("3A1EXAMPLEASG0005").status == "rejected_too_fast"  # Submitted after 8 s
    assert task("3A1EXAMPLEASG0003").status == "rejected_by_researcher"  # MTurk's rejection stands
    assert "2 rejected too fast (under 20 s)" in out and "3 accepted" in out
    assert "rejected too fast: row 2 (AssignmentId 3A1EXAMPLEASG0002): worked 12 s" in out
    assert "rejected too fast: row 5 (AssignmentId 3A1EXAMPLEASG0005): worked 8 s" in out


def test_keep_mturk_status_keeps_the_fast_approved_rows(study):
    out, _ = run(str(FULL), "--study", "legacy", "--keep-mturk-status")
    assert task("3A1EXAMPLEASG0002").status == "accepted" and task("3A1EXAMPLEASG0005").status == "accepted"
    assert "0 rejected too fast" in out and "5 accepted" in out


def test_every_other_column_is_kept_with_the_task_and_named(study):
    out, _ = run(str(FULL), "--study", "legacy")
    cols = task("3A1EXAMPLEASG0004").events["mturk"]["columns"]
    assert cols["Answer.comments"] == 'the second one, "sits", is wrong\nand so on'
    assert cols["Input.video_url"] == "https://example.org/clips/m2.mp4"
    assert cols["HITTypeId"] == "3ZK4EXAMPLETYPE9Q" and cols["Title"] == "Rank the descriptions of a human motion"
    assert cols["ApprovalTime"] == "Wed Mar 09 10:00:00 PST 2022"
    assert task("3A1EXAMPLEASG0003").events["mturk"]["columns"]["RejectionTime"] == "Wed Mar 09 10:01:00 PST 2022"
    kept = next(line for line in out.splitlines() if line.startswith("kept with each task"))
    for name in ("HITTypeId", "Title", "ApprovalTime", "RejectionTime", "Answer.comments", "Input.video_url"):
        assert name in kept


def test_pst_times_and_work_time(study):
    run(str(FULL), "--study", "legacy")
    t = task("3A1EXAMPLEASG0001")
    assert t.seconds_taken == 45
    assert t.first_served_at.isoformat() == "2022-03-08T10:11:36+00:00"  # 02:11:36 PST


def test_a_system_named_ground_truth_is_ground_truth(study):
    run(str(FULL), "--study", "legacy")
    assert System.objects.get(name="ground_truth").kind == System.Kind.GROUND_TRUTH
    assert System.objects.get(name="TM2T").kind == System.Kind.IMPORTED


def test_conflicting_caption_or_text_is_refused_per_row(study, tmp_path):
    header, rows = rows_of(FULL.read_bytes())
    rows[1]["Input.candidate_1"] = "a person strolls ahead"  # TM2T's caption for m1 differs from row 1's
    rows[5]["Input.text"] = "a woman hops"  # m2's text differs from rows 4-5
    path = write(tmp_path, rows, header)
    err = StringIO()
    with pytest.raises(CommandError, match="2 problem"):
        call_command("import_mturk_batch", path, "--study", "legacy", stdout=StringIO(), stderr=err)
    text = err.getvalue()
    assert not Task.objects.exists()
    assert ("row 2 (AssignmentId 3A1EXAMPLEASG0002): Input.candidate_1 'a person strolls ahead' differs from the "
            "stored caption of 'TM2T' for item 'm1' ('a person walks straight ahead')") in text
    assert "row 6 (AssignmentId 3A1EXAMPLEASG0006): Input.text 'a woman hops' differs from item 'm2'" in text
    out, err2 = run(path, "--study", "legacy", "--skip-bad-rows")
    assert "imported 4 rankings" in out and "2 rows skipped" in out and "differs" in err2
    assert not Task.objects.filter(events__mturk__assignment_id="3A1EXAMPLEASG0002").exists()


def test_zero_based_positions_are_detected_and_said(researcher, tmp_path):
    header, rows = rows_of(FULL.read_bytes())
    for r in rows:
        r["Answer.ranking"] = ",".join(str(int(x) - 1) for x in r["Answer.ranking"].replace(" ", "").split(","))
    rows[3]["Answer.ranking"] = "1,0"  # a 0-based partial list: positions 2 and 1, not 1 and 0
    out, _ = run(write(tmp_path, rows, header), "--study", "zb", "--create-study", "--owner", researcher.username)
    assert "positions in Answer.ranking read as 0-based: row 1 uses position 0" in out
    assert task("3A1EXAMPLEASG0002").ranking == [1, 0, 2]
    assert task("3A1EXAMPLEASG0004").ranking == [1, 0]


def test_the_papers_own_example_is_read_as_0_based(researcher, tmp_path):
    header = ["HITId", "AssignmentId", "WorkerId", "AssignmentStatus", "WorkTimeInSeconds", "Input.item_id",
              *[f"Input.system_{k}" for k in range(1, 7)], "Answer.ranking"]
    rows = [dict(zip(header, ["H1", "A1", "W1", "Approved", "40", "m1", "S0", "S1", "S2", "S3", "S4", "S5",
                              "2,1,3,4,5,0"]))]
    out, _ = run(write(tmp_path, rows, header), "--study", "paper", "--create-study", "--owner", researcher.username)
    assert "0-based: row 1 uses position 0" in out
    t = task("A1")
    assert t.ranking == [2, 1, 3, 4, 5, 0]
    names = {c.id: c.system.name for c in t.candidates_in_order()}
    assert [names[c] for c in t.ranked_candidates] == ["S2", "S1", "S3", "S4", "S5", "S0"]


def test_a_file_that_mixes_bases_is_refused_and_positions_can_be_given(study, tmp_path):
    header, rows = rows_of(FULL.read_bytes())
    rows[5]["Answer.ranking"] = "1,0,2"  # row 6 uses 0, row 1 uses 3 of 3
    path = write(tmp_path, rows, header)
    with pytest.raises(CommandError, match=r"mixes 0-based positions \(row 6 uses 0\) and 1-based ones \(row 1 uses 3"):
        run(path, "--study", "legacy")
    err = StringIO()
    with pytest.raises(CommandError, match="1 problem"):
        call_command("import_mturk_batch", path, "--study", "legacy", "--positions", "1", stdout=StringIO(), stderr=err)
    assert "refers to position 0, but positions run 1–3 for the 3 candidates shown (1-based, as given)" in err.getvalue()


def test_an_unclear_base_asks_for_positions(study, tmp_path):
    header, rows = rows_of(FULL.read_bytes())
    for r in rows:
        r["Answer.ranking"] = "1,2"  # never 0, never 3 of 3: could be either
    path = write(tmp_path, rows, header)
    with pytest.raises(CommandError, match="cannot tell whether Answer.ranking positions are 0- or 1-based"):
        run(path, "--study", "legacy")
    out, _ = run(path, "--study", "legacy", "--positions", "0")
    assert "read as 0-based, as given" in out and task("3A1EXAMPLEASG0001").ranking == [1, 2]


def test_work_time_past_the_hits_limit_is_refused(study, tmp_path):
    header, rows = rows_of(FULL.read_bytes())
    rows[0]["WorkTimeInSeconds"] = "1000000"
    err = StringIO()
    with pytest.raises(CommandError):
        call_command("import_mturk_batch", write(tmp_path, rows, header), "--study", "legacy", stdout=StringIO(),
                     stderr=err)
    assert ("row 1 (AssignmentId 3A1EXAMPLEASG0001): WorkTimeInSeconds 1e+06 is longer than the HIT's time limit "
            "(AssignmentDurationInSeconds 1800)") in err.getvalue()


def test_a_refused_import_with_create_study_leaves_no_study(researcher, tmp_path):
    header, rows = rows_of(FULL.read_bytes())
    rows[0]["AssignmentStatus"] = "Pending"
    with pytest.raises(CommandError):
        run(write(tmp_path, rows, header), "--study", "fresh", "--create-study", "--owner", researcher.username)
    assert not Study.objects.filter(slug="fresh").exists()


def test_a_reimport_counts_nothing_it_did_not_import(study):
    first, _ = run(str(FULL), "--study", "legacy")
    assert "1 partial lists" in first
    again, _ = run(str(FULL), "--study", "legacy")
    assert "imported 0 rankings" in again and "0 partial lists" in again and "6 already imported" in again
