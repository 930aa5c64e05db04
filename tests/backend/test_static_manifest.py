"""The site's static files go by content hash: collectstatic with the site's storage (backend/settings.py) writes
a manifest, pages name the hashed files, and WhiteNoise serves them for good (the other tests use plain names:
tests/conftest.py)."""
import json
import re

from django.core.management import call_command
from django.templatetags.static import static
from django.test import Client, override_settings

from backend import settings as site


def test_collectstatic_names_files_by_content_hash_and_whitenoise_serves_them_immutable(tmp_path):
    with override_settings(STORAGES=site.STORAGES, STATIC_ROOT=tmp_path, DEBUG=False):
        call_command("collectstatic", "--noinput", verbosity=0)
        manifest = json.loads((tmp_path / "staticfiles.json").read_text())["paths"]
        url = static("css/site.css")
        assert re.fullmatch(r"/static/css/site\.[0-9a-f]{12}\.css", url)
        assert url == f"/static/{manifest['css/site.css']}"
        response = Client().get(url)  # a new client: WhiteNoise reads STATIC_ROOT when its handler is made
        assert response.status_code == 200
        assert b"".join(response.streaming_content) == (tmp_path / "css" / "site.css").read_bytes()
        assert "immutable" in response["Cache-Control"]  # a new build gets a new name, so this one never changes
