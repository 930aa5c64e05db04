"""Gallery clips: the first clips of the MotionEval-Synth corpus (seed 0, the corpus the demo models learn
from), made on first use by the pure-NumPy corpus generator and then kept as ordinary clips."""
from django.conf import settings
from django.db import IntegrityError, transaction

from backend.demo.clips import store_clip
from backend.demo.models import GalleryClip

CORPUS_SEED = 0


def gallery(n: int | None = None) -> list[GalleryClip]:
    from worker.motion.synth.clip import clip_name, clip_seed, make_clip  # not .corpus: it writes texts (spaCy)

    n = settings.DEMO_GALLERY_CLIPS if n is None else n
    have = {g.index: g for g in GalleryClip.objects.select_related("clip").filter(index__lt=n)}
    for i in range(n):
        if i in have:
            continue
        synth = make_clip(clip_seed(CORPUS_SEED, i), name=clip_name(i))
        try:
            with transaction.atomic():
                clip = store_clip(synth.joints, source=f"MotionEval-Synth {synth.name}")
                have[i] = GalleryClip.objects.create(index=i, name=synth.name, captions=synth.captions, clip=clip)
        except IntegrityError:  # another request made it at the same time
            have[i] = GalleryClip.objects.select_related("clip").get(index=i)
    return [have[i] for i in range(n)]
