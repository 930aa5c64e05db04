"""The people's journeys on `make run`'s own processes: a visitor's text → motion (submit → first frame drawn, in
Chromium), "Describe this motion", and a researcher's study generation, first on an idle system, then again
while the example study's previews render and a 12-item study generates with every built-in system.

    .venv/bin/python bench/journeys.py [--requests 10]

It starts scripts/run.sh (its own var folder, Redis database 9 of the local Redis, a free port; rate limits
lifted, since every request comes from one loopback address), waits until every work class has its worker and
the seeded previews are done, then measures. Each busy figure is printed against the same requests on the
idle system in the same run. Targets on a 2-core box (issue 17): first frame p50 < 1 s and p95 < 2 s under the
background, describe < 1 s, 12 items x all built-in systems < 10 s.
"""
import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.demo import ARGS, MEASURE, load_average, pct
from tests.fixtures.services import free_port, live_workers

TEXTS = ["a person walks forward", "a person jumps twice", "someone waves with the right hand",
         "a person turns left", "a man squats down", "a person runs in a circle", "a person kicks with the left leg",
         "a person steps back", "a person raises both arms", "a person bows", "a person walks backward",
         "a person claps hands"]


def get_json(url: str, data: dict | None = None) -> tuple[int, dict]:
    req = urllib.request.Request(url, data=json.dumps(data).encode() if data is not None else None,
                                 headers={"Content-Type": "application/json", "Accept": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"{}")


def wait(predicate, seconds: float, what: str, log: Path):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.5)
    raise RuntimeError(f"{what} within {seconds:.0f} s; make run's log:\n{log.read_text()[-4000:]}")


class MakeRun:
    def __init__(self, tmp: Path):
        self.tmp, self.port = tmp, free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.redis = os.environ.get("REDIS_URL", "redis://127.0.0.1:6379/0").rsplit("/", 1)[0] + "/9"
        self.env = {**os.environ, "MOTIONEVAL_VAR": str(tmp), "REDIS_URL": self.redis, "PORT": str(self.port),
                    "CELERY_RESULT_BACKEND": self.redis, "MOTIONEVAL_LOG_DIR": str(tmp / "logs"),
                    "RATE_LIMITS_ENABLED": "0", "DEMO_RATE_LIMIT": "100000", "DEMO_QUEUE_CAP_PER_VISITOR": "100"}
        self.env.pop("DATABASE_URL", None)
        self.log = tmp / "run.log"
        # This process too, before anything imports the Celery settings (they read the environment once).
        os.environ.update({k: self.env[k] for k in ("MOTIONEVAL_VAR", "REDIS_URL", "CELERY_RESULT_BACKEND")})

    def __enter__(self):
        self.proc = subprocess.Popen(["scripts/run.sh"], cwd=ROOT, env=self.env, stdout=self.log.open("w"),
                                     stderr=subprocess.STDOUT, start_new_session=True)
        wait(lambda: "Built-in systems:" in self.log.read_text(), 300, "make run did not register its systems", self.log)
        wait(lambda: {"interactive", "batch", "render", "web"} <= {q for e in live_workers(self.redis).values()
                                                                  for q in e["queues"]}, 120,
             "not every work class had a worker", self.log)
        return self

    def __exit__(self, *exc):
        os.killpg(self.proc.pid, signal.SIGINT)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)

    def waiting(self) -> dict:
        return get_json(f"{self.base}/health.json")[1]["redis"]["waiting"]


def django_on(run: MakeRun):
    """This process on make run's own database, media and Redis (the ORM creates the bench's studies)."""
    os.environ.update({k: run.env[k] for k in ("MOTIONEVAL_VAR", "REDIS_URL", "CELERY_RESULT_BACKEND")})
    os.environ.setdefault("DJANGO_SETTINGS_MODULE", "backend.settings")
    # Playwright's sync API keeps an event loop in this thread; the ORM calls here are plain blocking ones.
    os.environ["DJANGO_ALLOW_ASYNC_UNSAFE"] = "true"
    import django

    django.setup()


def previews_pending() -> int:
    """Clips whose render has not finished (refresh: a finished render is recorded when someone asks)."""
    from backend.studies import previews
    from backend.studies.models import MotionClip

    return sum(previews.refresh(c) == "queued" for c in MotionClip.objects.filter(preview_state="queued"))


def rerender_previews() -> int:
    """The example study's previews queued again, as when it was first seeded (force: files are kept)."""
    from backend.studies import previews
    from backend.studies.models import MotionClip, Study

    study = Study.objects.get(slug="demo-captions")
    clips = list(previews.study_clips(study))
    from django.core.files.storage import default_storage

    for clip in clips:  # the content-hash cache would answer at once: remove what was rendered
        for ext in previews.FORMATS:
            name = previews.preview_name(clip, ext)
            if default_storage.exists(name):
                default_storage.delete(name)
        MotionClip.objects.filter(pk=clip.pk).update(preview_state="none")
        previews.queue_preview(MotionClip.objects.get(pk=clip.pk), force=True)
    return len(clips)


def generate_studies(tag: str) -> tuple[float, int]:
    """A 12-item caption study and a 12-description motion study, every built-in system on each; wall seconds
    from the first job sent to the last job done, and how many jobs."""
    from django.contrib.auth import get_user_model

    from backend.generation import jobs, systems
    from backend.generation.models import GenerationJob
    from backend.studies.models import Item, MotionClip, Study

    owner = get_user_model().objects.get(username="researcher")
    seeded = list(MotionClip.objects.filter(items__study__slug="demo-captions").distinct()[:12])
    cap = Study.objects.create(owner=owner, slug=f"bench-cap-{tag}", title="bench captions",
                               kind=Study.Kind.CAPTION_RANKING)
    mot = Study.objects.create(owner=owner, slug=f"bench-mot-{tag}", title="bench motions",
                               kind=Study.Kind.MOTION_RANKING)
    for i, clip in enumerate(seeded):
        Item.objects.create(study=cap, external_id=f"m{i}", motion=clip)
    for i, text in enumerate(TEXTS):
        Item.objects.create(study=mot, external_id=f"d{i}", text=text)
    inv = systems.worker_checkpoints()
    t0 = time.perf_counter()
    started = [jobs.start_for_study(s, systems.system_for(o), owner) for s in (cap, mot)
               for o in systems.offers_for(s, inv)]
    ids = [j.pk for j in started if j is not None]
    while GenerationJob.objects.filter(pk__in=ids, state__in=GenerationJob.ACTIVE).exists():
        time.sleep(0.05)
    return time.perf_counter() - t0, len(ids)


DESCRIBE = """async ([uid, seed]) => {
  const csrf = document.cookie.split('; ').find((c) => c.startsWith('csrftoken='))?.split('=')[1] || '';
  const headers = {'Content-Type': 'application/json', Accept: 'application/json', 'X-CSRFToken': csrf};
  const t0 = performance.now();
  let r = await fetch('/demo/api/describe', {method: 'POST', headers, body: JSON.stringify({clip: uid, seed})});
  let body = await r.json();
  if (!body.status) throw new Error(JSON.stringify(body));
  while (body.status === 'queued' || body.status === 'running') {
    await new Promise((res) => setTimeout(res, 30));
    body = await (await fetch(body.poll, {headers})).json();
  }
  if (body.status !== 'done') throw new Error(JSON.stringify(body));
  return performance.now() - t0;
}"""


def describe_round_trips(page, clip_uids: list[str], seed0: int) -> list[float]:
    """Submit → captions received, from the demo page (its session and CSRF token), as its button does."""
    return [page.evaluate(DESCRIBE, [uid, seed0 + i]) for i, uid in enumerate(clip_uids)]


def first_frames(page, seeds) -> tuple[list[float], list[str]]:
    runs = [page.evaluate(MEASURE, [s, 1]) for s in seeds]
    clips = page.evaluate("() => [...document.querySelectorAll('[data-clip-url]')].map(e => e.dataset.clipUrl)")
    uids = [c.split("/")[-1].split(".")[0] for c in clips][-len(seeds):]
    return [r["total"] for r in runs], uids


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--requests", type=int, default=10)
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    tmp = Path(tempfile.mkdtemp(prefix="bench-journeys-"))
    with MakeRun(tmp) as run:
        django_on(run)
        wait(lambda: previews_pending() == 0 and run.waiting()["render"] == 0, 600,
             "the seeded previews did not finish", run.log)
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.goto(f"{run.base}/demo/")
            page.fill("#prompt", "a person jumps forward twice then waves")
            page.evaluate(MEASURE, [1, 1])  # warm: bundle parsed, WebGL up, models loaded; untimed
            generate_studies("warm")  # the batch worker loads its checkpoints on first use: untimed
            idle_first, uids = first_frames(page, range(100, 100 + args.requests))
            idle_describe = describe_round_trips(page, [uids[-1]] * 5, 1000)  # new seeds: none cached
            idle_gen, n_jobs = generate_studies("idle")

            # The background: the example study's previews render again and a study generates meanwhile.
            n_clips = rerender_previews()
            busy_gen: dict = {}
            gen = threading.Thread(target=lambda: busy_gen.update(zip(("s", "n"), generate_studies("busy"))))
            time.sleep(0.5)  # the first renders are under way
            gen.start()
            busy_first, uids = first_frames(page, range(200, 200 + args.requests))
            busy_describe = describe_round_trips(page, [uids[-1]] * 5, 2000)
            renders_left = previews_pending()
            gen.join()
            browser.close()
        load = load_average()

    print(f"make run's own processes (interactive, batch, render, web workers; gunicorn); load average {load} at the end")
    print(f"background: {n_clips} seeded previews re-rendered ({renders_left} still rendering when the demo requests "
          f"ended) and {n_jobs} generation jobs (12 captions x every m2t system, 12 motions x every t2m system)")
    print(f"{'journey':44} {'idle p50':>9} {'idle p95':>9} {'busy p50':>9} {'busy p95':>9} {'busy/idle':>9}")
    for name, idle, busy in (("demo submit -> first frame drawn (ms)", idle_first, busy_first),
                             ("describe round trip (ms)", idle_describe, busy_describe)):
        print(f"{name:44} {pct(idle, .5):9.0f} {pct(idle, .95):9.0f} {pct(busy, .5):9.0f} {pct(busy, .95):9.0f} "
              f"{pct(busy, .5) / pct(idle, .5):9.2f}")
    print(f"{'study generation, all jobs done (s)':44} {idle_gen:9.2f} {'':9} {busy_gen['s']:9.2f} {'':9} "
          f"{busy_gen['s'] / idle_gen:9.2f}")
    checks = {"first frame p50 < 1 s under load": pct(busy_first, .5) < 1000,
              "first frame p95 < 2 s under load": pct(busy_first, .95) < 2000,
              "describe < 1 s (p50, under load)": pct(busy_describe, .5) < 1000,
              "12 items x all systems < 10 s (idle)": idle_gen < 10}
    for what, ok in checks.items():
        print(f"target {what}: {'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
