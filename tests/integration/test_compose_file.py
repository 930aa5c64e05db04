"""docker-compose.yml is validated by Debian's docker-compose (no engine runs here: config only)."""
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(shutil.which("docker-compose") is None,
                                reason="docker-compose (Debian package) not installed")
REQUIRED = {"SECRET_KEY": "s" * 50, "ALLOWED_HOSTS": "eval.example.org", "POSTGRES_PASSWORD": "pw"}


def compose(*args, env=REQUIRED) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if k not in REQUIRED}
    return subprocess.run(["docker-compose", "-f", "docker-compose.yml", *args], cwd=ROOT, capture_output=True, text=True,
                          check=False, env={**clean, **env})


def resolved() -> dict:
    """`docker-compose config` as data, parsed by the YAML module docker-compose itself runs on (python3-yaml;
    the project's venv has no YAML parser)."""
    out = compose("config").stdout
    parse = "import json, sys, yaml; print(json.dumps(yaml.safe_load(sys.stdin)))"
    python = Path(shutil.which("docker-compose")).read_text().split("\n")[0].removeprefix("#!").split()[0]
    return json.loads(subprocess.run([python, "-c", parse], input=out, capture_output=True, text=True, check=True).stdout)


def test_compose_file_is_valid():
    result = compose("config", "-q")
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize("missing", sorted(REQUIRED))
def test_compose_refuses_to_start_without_each_secret(missing):
    result = compose("config", "-q", env={k: v for k, v in REQUIRED.items() if k != missing})
    assert result.returncode != 0 and missing in result.stderr


def test_compose_describes_the_production_layout():
    config = resolved()
    services = config["services"]
    cmd = {name: s["command"] if isinstance(s.get("command"), str) else " ".join(s.get("command") or [])
           for name, s in services.items()}
    assert set(services) == {"web", "interactive", "batch", "render", "webworker", "redis", "postgres"}
    for name, service in services.items():
        assert service["restart"] == "unless-stopped", name
        assert service["healthcheck"]["test"], name
    # The web image (site and web-queue worker) is built without the models; the model worker with them.
    assert services["web"]["build"]["target"] == services["webworker"]["build"]["target"] == "web"
    for work_class in ("interactive", "batch", "render"):  # each class on its own, scaled on its own
        assert services[work_class]["build"]["target"] == "worker"
        assert f"-Q {work_class} " in cmd[work_class] and work_class in " ".join(services[work_class]["healthcheck"]["test"])
    assert "-Q web" in cmd["webworker"]
    web = services["web"]
    assert "migrate --noinput" in cmd["web"] and "gunicorn backend.wsgi" in cmd["web"]
    assert web["environment"]["DJANGO_SETTINGS_MODULE"] == "backend.settings_production"
    assert web["environment"]["ALLOWED_HOSTS"] == "eval.example.org,127.0.0.1"
    assert "health.json" in " ".join(web["healthcheck"]["test"])
    assert web["depends_on"]["postgres"]["condition"] == "service_healthy"
    assert "--appendonly yes" in cmd["redis"]
    volumes = {v.split(":")[1]: v.split(":")[0] for v in services["postgres"]["volumes"] + services["redis"]["volumes"]}
    assert volumes == {"/var/lib/postgresql/data": "pgdata", "/data": "redisdata"}
    assert {"media", "pgdata", "redisdata"} <= set(config["volumes"])


def test_dockerfile_installs_the_models_only_in_the_worker_target():
    text = (ROOT / "Dockerfile").read_text()
    stages = {}
    for block in text.split("\nFROM ")[1:]:
        stages[block.split()[2] if " AS " in block.split("\n")[0] else block.split()[0]] = block
    assert '-e ".[web]"' in stages["web"] and "worker]" not in stages["web"]
    assert '-e ".[worker]"' in stages["worker"] and "collectstatic" in stages["web"]
