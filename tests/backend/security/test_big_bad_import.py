"""An import of 100,000 bad rows answers with the first problems, the counts per kind and a download of
them all — a small page, not one line per row (it used to be a 28 MB page)."""
import csv
import io

import pytest
from django.urls import reverse

from tests.backend.studies.helpers import snapshot, upload

pytestmark = [pytest.mark.django_db, pytest.mark.slow]
N = 100_000


def _bad_rows() -> bytes:
    lines = ["item_id,system,caption"]
    for i in range(N):
        if i % 3 == 0:
            lines.append(f"bad id {i},sys,a caption")            # item id with spaces
        elif i % 3 == 1:
            lines.append(f"i{i},,a caption")                      # no system
        else:
            lines.append(f"i{i},sys,")                            # no caption
    return ("\n".join(lines) + "\n").encode()


def test_100k_bad_rows_give_a_small_page_with_counts_and_a_full_download(rc, make_study, client):
    make_study(slug="big")
    before = snapshot()
    r = upload(rc, "big", "captions.csv", _bad_rows())
    assert r.status_code == 400 and snapshot() == before
    html = r.content.decode()
    assert len(r.content) < 200_000, f"{len(r.content)} bytes"
    n_problems = len(r.context["plan"].problems)
    assert n_problems >= N
    assert f"{n_problems} problems: nothing will be imported" in html
    assert html.count('<li class="error">') == 50 and 'id="more-problems"' in html
    kinds = dict(r.context["problem_kinds"])
    assert sum(kinds.values()) == n_problems and len(kinds) <= 10  # the same mistake counts as one kind
    assert 'id="problem-kinds"' in html
    url = r.context["problems_url"]
    assert f'href="{url}"' in html
    download = rc.get(url)
    assert download.status_code == 200 and download["Content-Type"].startswith("text/csv")
    assert "attachment" in download["Content-Disposition"]
    rows = list(csv.reader(io.StringIO(download.content.decode())))
    assert rows[0] == ["where", "problem", "kind"] and len(rows) == n_problems + 1
    # The list is bound to the session that uploaded: another researcher's session (even the owner's
    # other browser) gets 410, an outsider 404 (the study's access check).
    other = type(rc)()
    other.force_login(r.wsgi_request.user)
    assert other.get(url).status_code == 410
    assert rc.get(reverse("studies:import_problems", args=["big", "nonexistent"])).status_code == 410
