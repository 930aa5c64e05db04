"""Ownership through the admin (every registered model, enumerated from the admin site) and through every
management command that takes a study (enumerated from Django's command registry)."""
from io import StringIO

import pytest
from django.contrib import admin
from django.contrib.auth.models import Permission
from django.core.management import CommandError, call_command, get_commands, load_command_class
from django.urls import reverse

from backend.raters.models import Task
from backend.studies.models import Study, StudyShare
from tests.backend.security.helpers import TITLE, fingerprint, make_victim

pytestmark = [pytest.mark.django_db]
STUDY_APPS = {"studies", "raters", "results"}


@pytest.fixture
def victim():
    v = make_victim()
    perms = Permission.objects.filter(content_type__app_label__in=STUDY_APPS)
    v.owner.user_permissions.set(perms)
    v.outsider.user_permissions.set(perms)
    return v


def _registered():
    return [(m, ma) for m, ma in admin.site._registry.items() if m._meta.app_label in STUDY_APPS]


def _victim_rows(model, ma, victim):
    """The rows of `model` that belong to the victim study (as the owner's admin sees them)."""
    class R:
        user = victim.owner
    return list(ma.get_queryset(R()).values_list("pk", flat=True))


def test_admin_lists_and_pages_hide_other_researchers_studies(client, victim):
    client.force_login(victim.outsider)
    checked = 0
    for model, ma in _registered():
        info = model._meta.app_label, model._meta.model_name
        rows = _victim_rows(model, ma, victim)
        page = client.get(reverse("admin:{}_{}_changelist".format(*info)))
        assert page.status_code == 200, model
        html = page.content.decode()
        assert TITLE not in html and victim.study.slug not in html, f"{model.__name__} list names the study"
        shared = {"System"}  # built-in systems are a shared catalogue (the demo study's are built-in ones)
        for pk in rows:
            change = reverse("admin:{}_{}_change".format(*info), args=[pk])
            if model.__name__ not in shared:
                assert f'href="{change}"' not in html, f"{model.__name__} {pk} listed to an outsider"
                assert client.get(change).status_code in (302, 403, 404), f"{model.__name__} {pk} opened"
            before = fingerprint()
            client.post(change, {})
            client.post(reverse("admin:{}_{}_delete".format(*info), args=[pk]), {"post": "yes"})
            assert fingerprint() == before, f"{model.__name__} {pk} changed by an outsider"
            checked += 1
    assert checked >= 20


def test_admin_actions_run_only_on_editable_rows(client, victim):
    StudyShare.objects.create(study=victim.study, user=victim.outsider, role="viewer")
    client.force_login(victim.outsider)
    url = reverse("admin:raters_assignment_changelist")
    assert str(victim.assignment.pk) in client.get(url).content.decode()  # a viewer sees it …
    before = fingerprint()
    client.post(url, {"action": "approve", "_selected_action": [victim.assignment.pk]})
    client.post(reverse("admin:studies_study_changelist"),
                {"action": "delete_selected", "_selected_action": [victim.study.pk], "post": "yes"})
    assert fingerprint() == before and Study.objects.filter(pk=victim.study.pk).exists()  # … but changes nothing


def test_admin_owner_sees_their_rows_and_the_sharing_inline(client, victim):
    client.force_login(victim.owner)
    html = client.get(reverse("admin:studies_study_change", args=[victim.study.pk])).content.decode()
    assert "Study shares" in html or "study share" in html.lower()
    assert str(victim.task.pk) in client.get(reverse("admin:raters_task_changelist")).content.decode()


def _study_commands():
    """Every management command of the backend apps, with whether it takes a study."""
    out = {}
    for name, app in get_commands().items():
        if not app.startswith("backend."):
            continue
        parser = load_command_class(app, name).create_parser("manage.py", name)
        dests = {a.dest for a in parser._actions}
        out[name] = (bool(dests & {"slug", "study"}), "as_user" in dests)
    return out


def test_every_command_that_takes_a_study_takes_as():
    commands = _study_commands()
    assert {"export_study", "import_mturk_batch", "expire_tasks", "seed_simulated_study"} <= set(commands)
    missing = [n for n, (takes, has_as) in commands.items() if takes and not has_as]
    assert not missing, f"commands that take a study but not --as: {missing}"


BATCH = ("HITId,AssignmentId,WorkerId,AssignmentStatus,Input.item_id,Input.system_1,Input.system_2,Answer.ranking\n"
         "H9,A9,W9,Approved,M001,Ground truth,TM2T beam 4,\"1,2\"\n")


def test_commands_refuse_other_researchers_studies(tmp_path, victim):
    slug, bob, alice = victim.study.slug, victim.outsider.username, victim.owner.username
    batch = tmp_path / "batch.csv"
    batch.write_text(BATCH)
    before = fingerprint()
    refused = [
        ("export_study", slug, "--out", str(tmp_path / "x"), "--as", bob),
        ("import_mturk_batch", str(batch), "--study", slug, "--as", bob),
        ("expire_tasks", "--study", slug, "--as", bob),
        ("seed_simulated_study", "--slug", slug, "--as", bob),
        ("seed_simulated_study", "--slug", slug, "--owner", bob),
        ("export_study", slug, "--out", str(tmp_path / "x"), "--as", "nobody"),
    ]
    for args in refused:
        with pytest.raises(CommandError):
            call_command(*args, stdout=StringIO(), stderr=StringIO())
    assert fingerprint() == before and not (tmp_path / "x").exists()
    # A viewer may export but not import; the owner may do both.
    StudyShare.objects.create(study=victim.study, user=victim.outsider, role="viewer")
    call_command("export_study", slug, "--out", str(tmp_path / "v"), "--no-figures", "--as", bob, stdout=StringIO())
    assert (tmp_path / "v" / "rankings.csv").exists()
    with pytest.raises(CommandError, match="not change"):
        call_command("import_mturk_batch", str(batch), "--study", slug, "--as", bob, stdout=StringIO())
    n = Task.objects.filter(assignment__study=victim.study).count()
    call_command("import_mturk_batch", str(batch), "--study", slug, "--as", alice, stdout=StringIO())
    assert Task.objects.filter(assignment__study=victim.study).count() == n + 1
    # expire_tasks --as without --study touches only the studies that user may edit.
    call_command("expire_tasks", "--as", bob, stdout=StringIO())
