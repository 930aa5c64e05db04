"""Protocol twins for mixed designs (issue 19): a copy of a study asking its items with another protocol, so
that the results can compare the two on the same items (Study.compare_with).

The twin is a draft owned by whoever made it, with the same settings, the same items by external_id (gold
flags included) and the same candidates from the same systems (merged ones stay merged); attention checks
are not copied, since Publish builds them. Nothing is shared with the source but the systems and the stored
clips, which are immutable.
"""
from django.db import transaction

from backend.studies.models import Candidate, Item, Study

# Fields that are not the design: who, when, where, what status, and the protocol itself.
NOT_COPIED = {"id", "slug", "title", "status", "owner", "created_at", "published_at", "closed_at", "protocol",
              "shown_per_task", "compare_with"}


class TwinRefused(ValueError):
    """Why no twin was made, for the researcher."""


def twin_slug(study: Study, protocol: str) -> str:
    base = f"{study.slug[:60]}-{protocol.replace('_', '-')}"
    slug, n = base, 2
    while Study.objects.filter(slug=slug).exists():
        slug, n = f"{base}-{n}", n + 1
    return slug


@transaction.atomic
def make_twin(study: Study, protocol: str, owner) -> Study:
    """A draft copy of `study` asking with `protocol`, compare_with set to `study`."""
    if protocol not in Study.Protocol.values:
        raise TwinRefused(f"“{protocol}” is not a protocol; choose one of {', '.join(Study.Protocol.values)}.")
    if protocol == study.protocol:
        raise TwinRefused(f"This study already asks with the {study.protocol_name} "
                          "protocol: a twin compares two different protocols.")
    fields = {f.attname: getattr(study, f.attname) for f in Study._meta.concrete_fields if f.name not in NOT_COPIED}
    label = Study.PROTOCOL_NAMES[protocol]
    twin = Study.objects.create(
        **fields, slug=twin_slug(study, protocol), title=f"{study.title} ({label})"[:200], owner=owner,
        protocol=protocol, compare_with=study,
        shown_per_task=study.shown_per_task if protocol == Study.Protocol.BEST_OF_N else None)
    for item in study.items.regular().prefetch_related("candidates"):
        copy = Item.objects.create(study=twin, external_id=item.external_id, motion_id=item.motion_id, text=item.text,
                                   is_gold=item.is_gold)
        made = {}
        candidates = sorted(item.candidates.all(), key=lambda c: (c.merged_into_id is not None, c.pk))
        for c in candidates:  # the candidates others are merged into first, so the links can be copied
            made[c.pk] = Candidate.objects.create(
                item=copy, system_id=c.system_id, text=c.text, motion_id=c.motion_id, raw_text=c.raw_text,
                merged_into=made.get(c.merged_into_id))
    return twin
