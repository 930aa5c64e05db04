"""Where a rater task cycle's server CPU goes: the real views in this process (Django's test client, the
production profile, a fresh PostgreSQL database on 127.0.0.1:5432), N raters' whole sessions, timed with
the process's CPU clock and profiled with cProfile.

    .venv/bin/python bench/rater_profile.py                 # 20 raters x 4 tasks, a table of where it goes
    .venv/bin/python bench/rater_profile.py --top 40        # and cProfile's top functions
    .venv/bin/python bench/rater_profile.py --baseline      # the same with the fast paths off too, interleaved
    .venv/bin/python bench/rater_profile.py --variants sessions,none --top 0   # one off; where the CPU goes
    .venv/bin/python bench/rater_profile.py --queries       # one rater's SQL, request by request

The rules run as they are: the study's 1 s minimum is met by moving the server clock (backend/raters/clock.py)
forward 2 s before each submission instead of waiting. No network, no gunicorn: what it measures is
Django's work per request (middleware, views, queries, templates); bench/load.py measures the stack.
"""
from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import urlencode

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.fixtures.stack import Stack, _csrf

# Where a function's own time is charged: the first pattern its file matches.
PARTS = [
    ("template rendering", ("django/template/", "django/templatetags/", "player_markup")),
    ("database driver + SQL compiler", ("psycopg", "django/db/backends/", "django/db/models/sql/")),
    ("ORM (querysets, models)", ("django/db/",)),
    ("sessions", ("django/contrib/sessions/", "django/core/signing")),
    ("CSRF", ("django/middleware/csrf",)),
    ("auth + messages", ("django/contrib/auth/", "django/contrib/messages/")),
    ("rate limit, CSP, dbretry", ("backend/ratelimit", "backend/csp", "backend/dbretry")),
    ("cache", ("django/core/cache/",)),
    ("URL resolving", ("django/urls/",)),
    ("request/response, middleware", ("django/core/handlers", "django/http/", "django/middleware/", "whitenoise",
                                      "django/test/")),
    ("rater code", ("backend/raters/", "backend/studies/")),
]


def part_of(filename: str) -> str:
    for name, patterns in PARTS:
        if any(p in filename for p in patterns):
            return name
    return "other (stdlib, Django utils)"


def one_rater(client, slug: str, pid: str, clock) -> int:
    """A rater's whole session; the number of submissions."""
    r = client.get(f"/r/{slug}/?" + urlencode({"PROLIFIC_PID": pid, "STUDY_ID": "p", "SESSION_ID": f"s-{pid}"}),
                   REMOTE_ADDR="10.0.0.1")
    r = client.post(f"/r/{slug}/consent/", {"csrfmiddlewaretoken": _csrf(r.content.decode()), "consent": "agree"})
    where = client.get(r["Location"])["Location"]  # /next/ -> the first task
    n = 0
    while "/task/" in where:
        page = client.get(where).content.decode()
        clock.advance(2)  # the study's minimum, met without waiting
        r = client.post(where, {"csrfmiddlewaretoken": _csrf(page), "ranking": "0,1,2,3", "events": ""})
        assert r["X-Submission-Outcome"] == "accepted", r["X-Submission-Outcome"]
        n += 1
        where = r["Location"]
    assert client.get(where).status_code == 200  # the completion page
    return n


def show_queries(slug: str, clock) -> None:
    from django.db import connection
    from django.test import Client
    from django.test.utils import CaptureQueriesContext

    client = Client()
    real = client.request

    def request(**kw):
        with CaptureQueriesContext(connection) as q:
            r = real(**kw)
        print(f"{kw['REQUEST_METHOD']} {kw['PATH_INFO']} -> {r.status_code}: {len(q)} queries")
        for x in q.captured_queries:
            print("    " + x["sql"][:300])
        return r

    client.request = request
    one_rater(client, slug, "queries-0", clock)


def _pg_cpu(pid: int) -> float:
    """CPU seconds of one PostgreSQL backend (this process's connection), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


_clients: dict = {}


def measure(slug: str, raters: int, profile: cProfile.Profile | None, clock, redis_pid: int = 0, variant: str = ""
            ) -> tuple[float, float, int]:
    """(this process's CPU seconds, its PostgreSQL backend's and Redis's, task cycles) for `raters` whole
    sessions. One handler per variant, its middleware built once (as in a gunicorn worker) at its first
    request, which the warm-up makes: building it (whitenoise indexes every static file) is not a request's
    cost. A new browser per rater."""
    from django.db import connection
    from django.test import Client

    cycles, cpu, pg = 0, 0.0, 0.0
    client = _clients.setdefault(variant, Client())
    for i in range(raters):
        client.cookies.clear()
        connection.ensure_connection()
        backend = connection.connection.info.backend_pid
        pg0, t0 = _pg_cpu(backend) + (_pg_cpu(redis_pid) if redis_pid else 0), time.process_time()
        if profile is not None:
            profile.enable()
        cycles += one_rater(client, slug, f"{slug}-{time.monotonic_ns()}", clock)
        if profile is not None:
            profile.disable()
        cpu += time.process_time() - t0
        if connection.connection is not None and connection.connection.info.backend_pid == backend:
            pg += _pg_cpu(backend) + (_pg_cpu(redis_pid) if redis_pid else 0) - pg0
    return cpu, pg, cycles


# Each fast path of this tree and how to turn it off (`--baseline`, `--variants`): name -> {setting: value off}.
FAST_PATHS = {"sessions": {"SESSION_ENGINE": "django.contrib.sessions.backends.db"},  # backend/sessions.py
              "prepared": {"RATER_PREPARED_STATEMENTS": False}}  # backend/raters/lookups.py execute


def configure(off: set[str], saved: dict = {}) -> None:  # noqa: B006 - this tree's values, kept on first call
    """Turn the fast paths in `off` off and the others on, on a fresh connection; settings are read when the
    next Client builds its middleware."""
    from django.conf import settings
    from django.db import connection

    if not saved:
        saved.update({k: getattr(settings, k) for path in FAST_PATHS.values() for k in path})
    for name, values in FAST_PATHS.items():
        for key, value in values.items():
            setattr(settings, key, value if name in off else saved[key])
    connection.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--raters", type=int, default=8, help="raters per round")
    ap.add_argument("--tasks", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--top", type=int, default=None, help="also profile a round: the parts, and cProfile's top N functions")
    ap.add_argument("--baseline", action="store_true", help="also the same with every fast path off (interleaved)")
    ap.add_argument("--variants", help="comma-separated runs, each the fast paths it turns off joined by '+' "
                                       "('none' for this tree; e.g. 'sessions+binding,sessions,binding,none')")
    ap.add_argument("--queries", action="store_true", help="print one rater's SQL, request by request")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="motioneval-profile-") as tmp:
        stack = Stack(Path(tmp), web_worker=False)
        stack.workdir.mkdir(parents=True, exist_ok=True)
        import psycopg

        from tests.fixtures.stack import PG_ADMIN
        with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{stack.db}"')
        try:
            stack.start_redis()
            stack.manage("migrate", "--noinput", "-v0")
            stack.manage("collectstatic", "--noinput", "-v0")
            every = "+".join(FAST_PATHS)
            runs = args.variants.split(",") if args.variants else [every, "none"] if args.baseline else ["none"]
            for name in runs:
                stack.seed(f"warm-{name.replace('+', '-')}", items=2 * args.tasks, k=1, per=args.tasks)
                stack.seed(f"run-{name.replace('+', '-')}", items=args.rounds * args.raters * args.tasks, k=1, per=args.tasks)
            os.environ.update(stack.env)
            os.environ["RATE_LIMITS_ENABLED"] = "0"  # one address for every client here
            import django

            django.setup()
            from django.conf import settings

            settings.ALLOWED_HOSTS.append("testserver")
            from backend.raters import clock

            if args.queries:
                configure(set(runs[0].split("+")) - {"none"})
                show_queries(f"warm-{runs[0].replace('+', '-')}", clock)
                return 0
            print(f"in-process rater cycles, production profile, PostgreSQL; load average {os.getloadavg()[0]:.2f}")
            totals = {name: [0.0, 0.0, 0] for name in runs}
            for name in runs:
                configure(set(name.split("+")) - {"none"})
                measure(f"warm-{name.replace('+', '-')}", 2, None, clock, variant=name)  # first requests: imports, template compilation
            for rnd in range(args.rounds):  # interleaved, so a change in the box's load hits both alike
                for name in runs:
                    configure(set(name.split("+")) - {"none"})
                    cpu, pg, cycles = measure(f"run-{name.replace('+', '-')}", args.raters, None, clock, stack.procs["redis"].pid,
                                              name)
                    for j, v in enumerate((cpu, pg, cycles)):
                        totals[name][j] += v
            for name in runs:
                cpu, pg, cycles = totals[name]
                label = "this tree" if name == "none" else f"{name} off"
                print(f"{label}: {cycles} task cycles ({args.raters} raters x {args.tasks} tasks x {args.rounds} rounds, each "
                      f"rater's study link, consent, /next/ and completion page included): Django {1000 * cpu / cycles:.1f} ms + "
                      f"PostgreSQL + Redis {1000 * pg / cycles:.1f} ms = {1000 * (cpu + pg) / cycles:.1f} ms of CPU per task cycle")
            print(f"load average at the end {os.getloadavg()[0]:.2f}")
            if args.top is not None:
                name = runs[-1]
                configure(set())
                prof = cProfile.Profile(time.process_time)  # CPU time: waiting for PostgreSQL is not this process's
                stack.seed("profiled", items=args.raters * args.tasks, k=1, per=args.tasks)
                _, _, cycles = measure("profiled", args.raters, prof, clock, variant="none")
                stats = pstats.Stats(prof)
                parts: dict[str, float] = {}
                for (filename, _, _), (_, _, tt, _, _) in stats.stats.items():
                    parts[part_of(filename)] = parts.get(part_of(filename), 0.0) + tt
                total = sum(parts.values())
                print(f"  {name}, own time by part (cProfile, {1000 * total / cycles:.1f} ms per cycle with its overhead):")
                for part, t in sorted(parts.items(), key=lambda kv: -kv[1]):
                    print(f"    {part:34s} {100 * t / total:5.1f} %  {1000 * t / cycles:6.2f} ms")
                if args.top:
                    stats.sort_stats(os.environ.get("PROFILE_SORT", "tottime")).print_stats(args.top)
        finally:
            stack.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
