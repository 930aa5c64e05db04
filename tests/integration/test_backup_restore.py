"""docs/deploying.md's backup and restore, without Docker: the same `pg_dump -Fc` / `pg_restore --clean
--if-exists --no-owner` and `tar` of the media folder, against a live installation (tests/fixtures/stack.py's
Stack) holding real rankings. After wiping the database schema and the media folder and restoring, every
ranking, assignment and media file is back byte for byte, and the site serves the study again."""
import hashlib
import shutil
import subprocess
import tarfile

import psycopg
import pytest

from tests.fixtures.stack import Stack, run_raters

pytestmark = [pytest.mark.integration, pytest.mark.postgres, pytest.mark.slow,
              pytest.mark.skipif(shutil.which("pg_dump") is None, reason="pg_dump (postgresql-client) not installed")]


def snapshot(stack):
    rows = stack.sql("SELECT t.id, t.status, t.ranking::text, t.submitted_at, a.completion_code, r.external_id "
                     "FROM raters_task t JOIN raters_assignment a ON a.id = t.assignment_id JOIN raters_rater r "
                     "ON r.id = a.rater_id ORDER BY t.id")
    media = {p.relative_to(stack.workdir / "media").as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
             for p in sorted((stack.workdir / "media").rglob("*")) if p.is_file()}
    return rows, media


def test_backup_and_restore_round_trip(tmp_path, postgres_server):
    stack = Stack(tmp_path / "stack", workers=1, threads=4, web_worker=False).start()
    try:
        stack.seed("backup", items=8, k=2, per=3)  # spare slots: every rater gets 3 (docs/platform.md)
        raters = run_raters(stack.port, "backup", 4, hold=1.05, max_seconds=120)
        assert all(r.completion_code for r in raters)
        before = snapshot(stack)
        assert len([row for row in before[0] if row[1] == "accepted"]) == 12 and before[1]

        dump, archive = tmp_path / "motioneval.dump", tmp_path / "media.tgz"
        with open(dump, "wb") as out:
            subprocess.run(["pg_dump", "-Fc", stack.db_url], stdout=out, check=True)
        with tarfile.open(archive, "w:gz") as tar:
            tar.add(stack.workdir / "media", arcname="media")

        # Disaster: the schema and the media are gone.
        with psycopg.connect(stack.db_url, autocommit=True) as conn:
            conn.execute("DROP SCHEMA public CASCADE")
            conn.execute("CREATE SCHEMA public")
        shutil.rmtree(stack.workdir / "media")
        assert stack.get("/r/backup/?PROLIFIC_PID=after")[0] >= 500

        with open(dump, "rb") as src:
            subprocess.run(["pg_restore", "-d", stack.db_url, "--clean", "--if-exists", "--no-owner"], stdin=src,
                           check=True, capture_output=True)
        with tarfile.open(archive) as tar:
            tar.extractall(stack.workdir, filter="data")
        assert snapshot(stack) == before
        status, body = stack.get("/r/backup/?PROLIFIC_PID=after-restore")
        assert status == 200, body[:500]
    finally:
        stack.stop()
