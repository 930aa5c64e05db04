"""docker-compose.yml is validated by Debian's docker-compose (no engine runs here: config only)."""
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(shutil.which("docker-compose") is None,
                                reason="docker-compose (Debian package) not installed")


def compose(*args) -> subprocess.CompletedProcess:
    return subprocess.run(["docker-compose", "-f", "docker-compose.yml", *args], cwd=ROOT, capture_output=True, text=True,
                          check=False)


def test_compose_file_is_valid():
    result = compose("config", "-q")
    assert result.returncode == 0, result.stderr


def test_compose_describes_the_scale_out_layout():
    services = set(compose("config", "--services").stdout.split())
    assert {"web", "worker", "webworker", "redis", "postgres"} <= services
    config = compose("config").stdout
    assert "-Q models" in config and "-Q web" in config
