"""The web role (the Django site under the production profile, and the web-queue worker) runs without the
model stack: a fresh process where torch, spaCy and pyrender cannot be imported loads the WSGI app, every
view behind every URL, and the backend's Celery tasks, and ends with none of them in sys.modules. The web
image installs only `.[web]` (pyproject.toml), and this is what makes that safe."""
import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
MODEL_STACK = ("torch", "spacy", "pyrender", "trimesh", "OpenGL", "en_core_web_sm", "imageio")

SCRIPT = textwrap.dedent("""
    import importlib.abc, sys
    BLOCKED = set(sys.argv[1].split(","))

    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ImportError(f"{name} is not installed in the web image")
            return None

    sys.meta_path.insert(0, Block())
    from backend.wsgi import application  # noqa: F401 - django.setup() under the production profile
    from django.urls import get_resolver
    from backend.celery import app

    def walk(patterns):
        for p in patterns:
            if hasattr(p, "url_patterns"):
                walk(p.url_patterns)
            else:
                p.callback  # imports the view's module
    walk(get_resolver().url_patterns)
    app.loader.import_default_modules()
    from django.conf import settings
    assert not settings.DEBUG and settings.SESSION_COOKIE_SECURE, "not the production profile"
    print("tasks", len([t for t in app.tasks if t.startswith("backend.")]))
    print("loaded", sorted({m.split(".")[0] for m in sys.modules} & BLOCKED))
""")


def test_web_process_imports_nothing_of_the_model_stack(tmp_path):
    env = {**os.environ, "DJANGO_SETTINGS_MODULE": "backend.settings_production", "SECRET_KEY": "k" * 50,
           "ALLOWED_HOSTS": "eval.example.org", "PYTHONPATH": str(ROOT), "MOTIONEVAL_VAR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", SCRIPT, ",".join(MODEL_STACK)], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = dict(line.split(" ", 1) for line in out.stdout.strip().splitlines())
    assert int(lines["tasks"]) > 0
    assert lines["loaded"] == "[]"


def test_the_web_extra_leaves_the_model_stack_to_the_worker_extra():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    name = lambda req: req.split("[")[0].split("=")[0].lower()
    web = {name(r) for r in project["dependencies"] + project["optional-dependencies"]["web"]}
    worker = {name(r) for r in project["optional-dependencies"]["worker"]}
    assert {"django", "gunicorn", "whitenoise", "psycopg", "celery"} <= web
    assert {"torch", "spacy", "pyrender"} <= worker and not {"torch", "spacy", "pyrender", "trimesh"} & web
    assert "django" not in worker  # the worker never imports Django


def test_production_profile_refuses_to_start_without_its_secrets(tmp_path):
    base = {**os.environ, "DJANGO_SETTINGS_MODULE": "backend.settings_production", "PYTHONPATH": str(ROOT),
            "MOTIONEVAL_VAR": str(tmp_path)}
    for missing, env in (("SECRET_KEY", {"ALLOWED_HOSTS": "h"}), ("ALLOWED_HOSTS", {"SECRET_KEY": "k" * 50})):
        clean = {k: v for k, v in base.items() if k not in {"SECRET_KEY", "ALLOWED_HOSTS"}}
        out = subprocess.run([sys.executable, "manage.py", "check"], cwd=ROOT, env={**clean, **env}, capture_output=True,
                             text=True, timeout=120, check=False)
        assert out.returncode != 0 and f"{missing} must be set" in out.stderr, out.stderr[-2000:]
