"""Changing who a study is shared with (the owner's sharing form on the study page). Who may call these is
decided by backend/studies/access.py; this module only checks that the change itself makes sense."""
from django.contrib.auth import get_user_model

from backend.studies.access import is_researcher
from backend.studies.models import Study, StudyShare


class ShareRefused(ValueError):
    """The change names no researcher, the owner, or an unknown role; the message says which."""


def share(study: Study, username: str, role: str) -> tuple[StudyShare, bool]:
    """Share `study` with the researcher `username` as `role` (or change their role). Returns (share, created)."""
    username = (username or "").strip()
    if role not in StudyShare.Role.values:
        raise ShareRefused(f"unknown role {role!r}: choose viewer or editor")
    if not username:
        raise ShareRefused("name the researcher to share with (their user name)")
    user = get_user_model().objects.filter(username=username).first()
    if user is None or not is_researcher(user):
        raise ShareRefused(f"no researcher account named {username!r} (researchers are active staff accounts)")
    if user.pk == study.owner_id:
        raise ShareRefused(f"{username} owns this study already")
    return StudyShare.objects.update_or_create(study=study, user=user, defaults={"role": role})


def unshare(study: Study, username: str) -> bool:
    """Stop sharing `study` with `username`; False when it was not shared with them."""
    n, _ = StudyShare.objects.filter(study=study, user__username=(username or "").strip()).delete()
    return bool(n)
