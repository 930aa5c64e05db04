"""Test data of the backend layer, made directly with the models. tests/backend/conftest.py wraps these in
the layer's fixtures (researcher, rc, make_study); helpers that run outside a fixture call them too."""
from django.contrib.auth import get_user_model

from backend.studies.models import Study

RESEARCHER = "researcher"
RESEARCHER_PASSWORD = "pw-researcher-1"


def researcher(username: str = RESEARCHER, staff: bool = True):
    """The researcher account (staff), created once per test database."""
    user, created = get_user_model().objects.get_or_create(username=username, defaults={"is_staff": staff})
    if created:
        user.set_password(RESEARCHER_PASSWORD)
        user.save()
    return user


def make_study(**fields) -> Study:
    """An empty study owned by the researcher (a draft unless `status` says otherwise)."""
    fields.setdefault("slug", f"s{Study.objects.count() + 1}")
    fields.setdefault("title", "A study")
    fields.setdefault("owner", researcher())
    return Study.objects.create(**fields)
