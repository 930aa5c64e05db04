"""Demo latency: submit → first frame drawn, in headless Chromium against a real server and a warm worker.

    .venv/bin/python bench/demo.py [--requests 20] [--checkpoints DIR] [--samples 1]

Starts a private Redis, one model worker (kept warm by two untimed requests), the Django server on a
temporary SQLite database and the web worker that stores the results, and Chromium on /demo/. Each timed request uses a new seed (so none is answered
from the cache) and is measured in the page from the click on Generate to the first frame the new player
draws. Baselines from the same run: the bare Celery round trip of `demo.generate` from Python (what the
model work costs, without HTTP, storing or the browser) and of `worker.ping` (the queue alone). Without
--checkpoints it uses the shipped demo models when `worker/tm2t/demo_checkpoints` has them, else tiny
random-weight checkpoints (the same plumbing, noise motions of up to 196 frames).
"""
import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.fixtures.services import (
    MODEL_QUEUES,
    free_port,
    point_app_at,
    start_redis,
    start_web_worker,
    start_worker,
    stop,
)
from tests.fixtures.tiny_models import build_demo_root, shipped_demo_models

ARGS = ["--disable-quic", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
MEASURE = """async ([seed, samples]) => {
  document.getElementById('seed').value = String(seed);
  document.querySelector(`input[name=samples][value="${samples}"]`).checked = true;
  const before = (window.motionEvalHooks?.players || []).length;
  const t0 = performance.now();
  document.querySelector('#t2m-form button[type=submit]').click();
  for (;;) {
    const fresh = (window.motionEvalHooks?.players || []).slice(before);
    if (fresh.some((p) => p.state.renders > 0)) {
      const total = performance.now() - t0;
      const done = (part) => performance.getEntriesByType('resource').filter((e) => e.name.includes(part) &&
        e.startTime >= t0).map((e) => e.responseEnd - t0);
      return { total, api: Math.min(...done('/demo/api/')), clip: Math.max(...done('.mclip')) };
    }
    const err = document.querySelector('#t2m-status [role=alert]');
    if (err) throw new Error(err.textContent);
    await new Promise((r) => requestAnimationFrame(r));
  }
}"""


def pct(values, q):
    s = sorted(values)
    return s[min(len(s) - 1, max(0, round(q * (len(s) - 1))))]


def load_average() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def start_server(env: dict, port: int, log: Path) -> subprocess.Popen:
    subprocess.run([sys.executable, "manage.py", "migrate", "--noinput", "-v0"], cwd=ROOT, env=env, check=True)
    # the pages name static files by content hash, from the manifest collectstatic writes (backend/settings.py)
    subprocess.run([sys.executable, "manage.py", "collectstatic", "--noinput", "-v0"], cwd=ROOT, env=env, check=True)
    proc = subprocess.Popen([sys.executable, "manage.py", "runserver", "--noreload", "--skip-checks",
                             f"127.0.0.1:{port}"], cwd=ROOT, env=env,
                            stdout=log.open("w"), stderr=subprocess.STDOUT)
    import urllib.request
    for _ in range(200):
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/demo/api/health", timeout=5)
            return proc
        except OSError:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError(f"the server did not start: {log.read_text()[-2000:]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--requests", type=int, default=20)
    ap.add_argument("--samples", type=int, default=1, choices=(1, 2, 3))
    ap.add_argument("--checkpoints", type=Path, default=None)
    args = ap.parse_args(argv)

    from playwright.sync_api import sync_playwright

    from worker.celery_app import app

    tmp = Path(tempfile.mkdtemp(prefix="bench-demo-"))
    if args.checkpoints:
        root, which = args.checkpoints, f"checkpoints under {args.checkpoints}"
    elif shipped_demo_models():
        root, which = tmp / "empty-checkpoints", "the shipped demo models"  # an empty root: only demo/… is found
        root.mkdir()
    else:
        root, which = build_demo_root(tmp / "checkpoints"), "tiny random-weight checkpoints (no demo models shipped)"
    redis_proc, url = start_redis(tmp)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "REDIS_URL": url, "CELERY_RESULT_BACKEND": url,
           "MEDIA_ROOT": str(tmp / "media"), "MOTIONEVAL_CHECKPOINTS": str(root), "MOTIONEVAL_VAR": str(tmp / "var"),
           "DATABASE_URL": f"sqlite:///{tmp / 'bench.sqlite3'}", "DEMO_RATE_LIMIT": "100000",
           "RATE_LIMIT_DEMO": "1000000/m", "RATE_LIMIT_DEMO_IP": "1000000/m",  # one loopback address for all
           "DEMO_QUEUE_CAP_PER_VISITOR": "100", "WHITENOISE_USE_FINDERS": "1", "OMP_NUM_THREADS": "1",
           "ALLOWED_HOSTS": "127.0.0.1,localhost"}
    os.environ.update({k: env[k] for k in ("MEDIA_ROOT", "MOTIONEVAL_CHECKPOINTS")})
    worker = start_worker(app, "worker.celery_app", MODEL_QUEUES, url, tmp / "worker.log", env=env,
                          ready=lambda a: a.send_task("worker.ping").get(timeout=2) == "pong")
    port = free_port()
    server = start_server(env, port, tmp / "server.log")  # migrates the database the web worker stores into
    web = start_web_worker(url, env["DATABASE_URL"], tmp / "media", tmp / "web.log")
    try:
        point_app_at(app, url)
        kwargs = {"texts": ["a person jumps forward twice then waves"], "n_samples": args.samples,
                  "checkpoint": "demo/t2m", "top_k": 100, "temperature": 1.0}
        for seed in (10_001, 10_002):  # warm: models loaded, spaCy loaded, code paths touched
            app.send_task("demo.generate", kwargs={**kwargs, "seed": seed}, queue="interactive").get(timeout=120)
        ping, task = [], []
        for i in range(args.requests):
            t = time.perf_counter()
            app.send_task("worker.ping", queue="interactive").get(timeout=10)
            ping.append((time.perf_counter() - t) * 1000)
            t = time.perf_counter()
            app.send_task("demo.generate", kwargs={**kwargs, "seed": 20_000 + i}, queue="interactive").get(timeout=60)
            task.append((time.perf_counter() - t) * 1000)

        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.goto(f"http://127.0.0.1:{port}/demo/")
            page.fill("#prompt", kwargs["texts"][0])
            page.evaluate(MEASURE, [1, args.samples])  # warm the page (bundle parsed, WebGL up); untimed
            runs = [page.evaluate(MEASURE, [30_000 + i, args.samples]) for i in range(args.requests)]
            first = [r["total"] for r in runs]
            browser.close()
    finally:
        stop(server)
        stop(web)
        stop(worker)
        stop(redis_proc)

    p50, p95 = pct(first, 0.5), pct(first, 0.95)
    print(f"models: {which}; {args.requests} requests, {args.samples} sample(s) each; "
          f"load average {load_average()} (1/5/15 min) at the end")
    print(f"{'what':54} {'p50 ms':>8} {'p95 ms':>8} {'x p50 of task':>14}")
    t50 = pct(task, 0.5)
    for name, vals in (("Celery round trip of worker.ping (queue only)", ping),
                       ("Celery round trip of demo.generate (baseline)", task),
                       ("submit -> API answer with the result, in Chromium", [r["api"] for r in runs]),
                       ("submit -> clip bytes received", [r["clip"] for r in runs]),
                       ("submit -> first frame drawn, in Chromium", first)):
        print(f"{name:54} {pct(vals, 0.5):8.0f} {pct(vals, 0.95):8.0f} {pct(vals, 0.5) / t50:14.2f}")
    print(f"target p50 < 1000 ms: {'met' if p50 < 1000 else 'NOT met'} ({p50:.0f} ms; p95 {p95:.0f} ms; "
          f"mean {statistics.mean(first):.0f} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
