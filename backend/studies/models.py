"""The study domain (docs/design.md, "Domain model"): what is judged and where candidates come from."""
import hashlib
import io
import uuid

import numpy as np
from django.conf import settings
from django.core.files.base import ContentFile
from django.core.validators import MaxValueValidator, MinValueValidator
from django.db import models

from worker.motion.skeleton import get_skeleton


def npy_bytes(array) -> bytes:
    """A float32 array as the bytes of a C-ordered ``.npy`` (what clips store and their sha256 is taken of)."""
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(array, dtype=np.float32), allow_pickle=False)
    return buf.getvalue()


class System(models.Model):
    """A named source of candidates. Raters never see it."""

    class Kind(models.TextChoices):
        GROUND_TRUTH = "ground_truth", "Ground truth"
        BUILTIN = "builtin", "Built-in model"
        IMPORTED = "imported", "Imported outputs"
        ATTENTION = "attention", "Attention-check distractor"

    class Generator(models.TextChoices):
        NONE = "", "—"
        MOTION2TEXT = "motion2text", "motion → text"
        TEXT2MOTION = "text2motion", "text → motion"

    name = models.CharField(max_length=100, unique=True)
    kind = models.CharField(max_length=20, choices=Kind.choices, default=Kind.IMPORTED)
    generator = models.CharField(max_length=20, choices=Generator.choices, blank=True, default="")
    # Checkpoint name in the worker's registry and decoding parameters (beam size, top-k, temperature...).
    checkpoint = models.CharField(max_length=200, blank=True)
    decoding = models.JSONField(default=dict, blank=True)
    description = models.TextField(blank=True)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["name"]

    def __str__(self):
        return self.name


class MotionClip(models.Model):
    """Joint positions (T, J, 3) float32 in metres, stored as .npy in media storage."""

    class Skeleton(models.TextChoices):
        HUMANML3D = "humanml3d", "HumanML3D (22 joints, 20 fps)"
        KIT = "kit", "KIT-ML (21 joints, 12.5 fps)"

    # The public, opaque id: clip URLs carry only this, never the system or file name.
    uid = models.UUIDField(default=uuid.uuid4, unique=True, editable=False)
    joints = models.FileField(upload_to="clips/")
    features = models.FileField(upload_to="features/", blank=True)
    skeleton = models.CharField(max_length=20, choices=Skeleton.choices, default=Skeleton.HUMANML3D)
    fps = models.FloatField(default=20.0)
    n_frames = models.PositiveIntegerField()
    n_joints = models.PositiveSmallIntegerField()
    source = models.CharField(max_length=300, blank=True, help_text="Where the clip came from, for researchers only.")
    sha256 = models.CharField(max_length=64, db_index=True)
    created_at = models.DateTimeField(auto_now_add=True)

    class Preview(models.TextChoices):
        NONE = "none", "Not requested"
        QUEUED = "queued", "Being made"
        READY = "ready", "Ready"
        FAILED = "failed", "Failed"

    # The pre-rendered MP4/PNG (backend/studies/previews.py keeps these in step with media storage).
    preview_state = models.CharField(max_length=10, choices=Preview.choices, default=Preview.NONE)
    preview_task_id = models.CharField(max_length=64, blank=True)
    preview_requested_at = models.DateTimeField(null=True, blank=True)
    preview_error = models.TextField(blank=True)

    def __str__(self):
        return f"{self.source or self.uid} ({self.n_frames} frames)"

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps if self.fps else 0.0

    @classmethod
    def from_joints(cls, joints, *, source: str, features=None, data: bytes | None = None) -> "MotionClip":
        """An unsaved clip of validated joints (T, 22 or 21, 3) in metres: its ``.npy`` (and the features', if
        given) written to media storage under the clip's opaque uid, sha256 set. The caller saves it or
        bulk-creates it, and deletes ``clip.files()`` if its transaction fails. ``data`` is the joints' npy bytes
        when the caller already has them."""
        skeleton = get_skeleton(int(joints.shape[1]))
        data = npy_bytes(joints) if data is None else data
        clip = cls(skeleton=skeleton.name, fps=float(skeleton.fps), n_frames=int(joints.shape[0]),
                   n_joints=int(joints.shape[1]), source=source[:300], sha256=hashlib.sha256(data).hexdigest())
        clip.joints.save(f"{clip.uid.hex}.npy", ContentFile(data), save=False)
        if features is not None:
            clip.features.save(f"{clip.uid.hex}.npy", ContentFile(npy_bytes(features)), save=False)
        return clip

    def files(self) -> list:
        """The stored files of this clip (joints, and features when kept)."""
        return [f for f in (self.joints, self.features) if f]


class Study(models.Model):
    class Kind(models.TextChoices):
        CAPTION_RANKING = "caption_ranking", "Caption ranking (motion → text)"
        MOTION_RANKING = "motion_ranking", "Motion ranking (text → motion)"

    class Status(models.TextChoices):
        DRAFT = "draft", "Draft"
        GENERATING = "generating", "Generating"
        READY = "ready", "Ready"
        LIVE = "live", "Live"
        CLOSED = "closed", "Closed"

    # Items, candidates and settings change only in these (the moves between statuses: backend/studies/status.py).
    EDITABLE_STATUSES = (Status.DRAFT, Status.READY)

    class Provider(models.TextChoices):
        INHOUSE = "inhouse", "In-house invite link"
        PROLIFIC = "prolific", "Prolific"
        MTURK_LEGACY = "mturk", "MTurk-style parameters (legacy)"

    slug = models.SlugField(max_length=80, unique=True)
    title = models.CharField(max_length=200)
    kind = models.CharField(max_length=20, choices=Kind.choices, default=Kind.CAPTION_RANKING)
    status = models.CharField(max_length=20, choices=Status.choices, default=Status.DRAFT)
    owner = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.PROTECT, related_name="studies")
    instructions = models.TextField(blank=True)
    consent_text = models.TextField(blank=True)

    candidates_per_item = models.PositiveSmallIntegerField(default=6, validators=[MinValueValidator(2), MaxValueValidator(10)])
    ratings_per_item = models.PositiveSmallIntegerField(default=3, validators=[MinValueValidator(1), MaxValueValidator(100)])
    items_per_assignment = models.PositiveSmallIntegerField(default=5, validators=[MinValueValidator(1), MaxValueValidator(200)])
    min_seconds = models.PositiveSmallIntegerField(default=20, help_text="Submissions sooner than this after the task was first served are rejected.")
    require_full_playback = models.BooleanField(default=False, help_text="Every clip must have been played through once before Submit is accepted.")
    show_submit_countdown = models.BooleanField(
        default=False, help_text="Raters see when Submit becomes possible (a countdown to the minimum time) and an earlier "
                                 "submission is refused and kept, not rejected. Off: the paper's silent rule (docs/platform.md).")
    assignment_timeout_minutes = models.PositiveIntegerField(default=60, help_text="Unfinished tasks return to the pool after this.")
    # Identical candidates of one item (backend/studies/duplicates.py): off, they are merged and shown once.
    keep_duplicate_candidates = models.BooleanField(
        default=False, help_text="Show identical candidates of an item (the same caption once normalised, the same "
                                 "motion file) separately. Off (recommended): raters see one of them and its rank is "
                                 "credited to every system that produced it.")
    # Model captions are lemmas ("a person walk ... four step"): realised at generation (worker/tm2t/realise.py),
    # each candidate keeping the model's own words in raw_text. Caption studies only.
    realise_model_captions = models.BooleanField(
        default=True, help_text="Inflect the built-in models' captions (\"a person walks ... four steps\" for the "
                                "model's \"a person walk ... four step\") so that raters cannot tell them by their "
                                "grammar; the model's own words are kept beside them in the exports and results. "
                                "Applies to captions generated from now on.")

    # What a task asks (docs/platform.md, "Protocols"); backend/raters/answers.py is the one reader of these.
    class Protocol(models.TextChoices):
        RANKING = "ranking", "Ranking (every candidate, most to least preferred)"
        PAIRWISE = "pairwise", "Pairwise (A or B, about the same, both bad)"
        BEST_OF_N = "best_of_n", "Best of N (choose one of 2–4, all good, all bad)"

    # The protocols' short names in running text ("a best-of-N twin", "asks with the pairwise protocol").
    PROTOCOL_NAMES = {Protocol.RANKING: "ranking", Protocol.PAIRWISE: "pairwise", Protocol.BEST_OF_N: "best-of-N"}

    protocol = models.CharField(max_length=20, choices=Protocol.choices, default=Protocol.RANKING)
    shown_per_task = models.PositiveSmallIntegerField(
        null=True, blank=True, validators=[MinValueValidator(2), MaxValueValidator(4)],
        help_text="Best of N: candidates shown side by side per task, 2–4 (empty: 4, or fewer when an item has "
                  "fewer). Ranking shows every candidate; pairwise always shows 2.")
    # [{"key": slug, "question": text}, ...]; [] is one implicit criterion "overall". Two or more: per-criterion.
    criteria = models.JSONField(default=list, blank=True)
    # A protocol twin of another study (same items and candidates), for mixed designs.
    compare_with = models.ForeignKey("self", null=True, blank=True, on_delete=models.SET_NULL, related_name="compared_by")
    adaptive_allocation = models.BooleanField(
        default=False, help_text="Give the next tasks to the items whose comparisons are least settled (issue 20).")
    # Written by the results app after each refit of an adaptive study (backend/results/allocation.py):
    # {"systems": {system id: overlap score}, "n_rankings": ratings the refit used}; read by backend/raters/adaptive.py.
    allocation_scores = models.JSONField(default=dict, blank=True, editable=False)

    # Qualification ("master"): pass the quiz built from gold items, or an approval record.
    requires_qualification = models.BooleanField(default=False)
    quiz_size = models.PositiveSmallIntegerField(default=3)
    quiz_pass_fraction = models.FloatField(default=1.0, validators=[MinValueValidator(0.0), MaxValueValidator(1.0)])
    qualify_min_approval_rate = models.FloatField(default=0.95, validators=[MinValueValidator(0.0), MaxValueValidator(1.0)])
    qualify_min_approved_tasks = models.PositiveIntegerField(default=20)

    attention_check_rate = models.FloatField(default=0.0, validators=[MinValueValidator(0.0), MaxValueValidator(1.0)], help_text="Share of tasks that are automatic attention checks.")
    max_failed_checks = models.PositiveSmallIntegerField(default=2, help_text="Failing this many checks ends the assignment (Prolific's policy: 2).")

    provider = models.CharField(max_length=20, choices=Provider.choices, default=Provider.INHOUSE)
    invite_token = models.CharField(max_length=40, blank=True, help_text="In-house links must carry ?invite=<token> when set.")
    completion_code = models.CharField(max_length=40, blank=True)
    code_failed_attention = models.CharField(max_length=40, blank=True)
    code_no_consent = models.CharField(max_length=40, blank=True)
    completion_redirect = models.URLField(blank=True, help_text="e.g. https://app.prolific.com/submissions/complete?cc={code}")

    seed = models.BigIntegerField(default=0, help_text="Seeds candidate orders and attention checks, for replication.")
    created_at = models.DateTimeField(auto_now_add=True)
    published_at = models.DateTimeField(null=True, blank=True)
    closed_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-created_at"]
        verbose_name_plural = "studies"

    def __str__(self):
        return self.title

    @property
    def protocol_name(self) -> str:
        return self.PROTOCOL_NAMES[self.protocol]

    @property
    def is_editable(self) -> bool:
        """Draft or ready: its items, candidates and settings may still change (not yet published)."""
        return self.status in self.EDITABLE_STATUSES


def regular_items_q(via: str = "") -> models.Q:
    """The regular-item condition through a relation, for filters and annotations on other models
    (``regular_items_q("item__")`` on candidates); on items themselves use ``Item.objects.regular()``."""
    return models.Q(**{f"{via}check_kind": ""})


class ItemQuerySet(models.QuerySet):
    def regular(self):
        """The items raters rate for the results: not the attention checks built from them."""
        return self.filter(regular_items_q())

    def checks(self):
        """The attention checks built from regular items."""
        return self.exclude(check_kind="")


class Item(models.Model):
    """What is judged: a motion (caption ranking) or a description (motion ranking)."""

    objects = ItemQuerySet.as_manager()

    class Check(models.TextChoices):
        NONE = "", "Regular item"
        OTHER_CLIP = "other_clip", "Caption from another clip"
        LR_SWAP = "lr_swap", "Caption with left/right swapped"
        FROZEN = "frozen", "Frozen clip"
        REVERSED = "reversed", "Time-reversed clip"
        MIRRORED = "mirrored", "Mirrored clip"

    study = models.ForeignKey(Study, on_delete=models.CASCADE, related_name="items")
    external_id = models.CharField(max_length=100)
    motion = models.ForeignKey(MotionClip, null=True, blank=True, on_delete=models.PROTECT, related_name="items")
    text = models.TextField(blank=True)
    # Gold items feed the qualification quiz; their ground truth must be ranked first.
    is_gold = models.BooleanField(default=False)
    # Attention checks are built from a regular item; the distractor must lose to the ground truth.
    check_kind = models.CharField(max_length=20, choices=Check.choices, blank=True, default="")
    check_source = models.ForeignKey("self", null=True, blank=True, on_delete=models.CASCADE, related_name="checks")
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["id"]
        constraints = [models.UniqueConstraint(fields=["study", "external_id"], name="unique_item_per_study")]

    def __str__(self):
        return f"{self.study.slug}/{self.external_id}"


class Candidate(models.Model):
    """One system's output for one item: a caption or a motion."""

    item = models.ForeignKey(Item, on_delete=models.CASCADE, related_name="candidates")
    system = models.ForeignKey(System, on_delete=models.PROTECT, related_name="candidates")
    text = models.TextField(blank=True)
    motion = models.ForeignKey(MotionClip, null=True, blank=True, on_delete=models.PROTECT, related_name="candidates")
    # A realised model caption's own words (the model's lemmas, study.realise_model_captions); blank otherwise.
    raw_text = models.TextField(blank=True)
    # Set when this candidate is identical to another candidate of the same item (backend/studies/duplicates.py):
    # raters see only that one, and the rank it gets is credited to this candidate's system too.
    merged_into = models.ForeignKey("self", null=True, blank=True, on_delete=models.SET_NULL, related_name="merged")
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["id"]
        constraints = [models.UniqueConstraint(fields=["item", "system"], name="one_candidate_per_system")]

    def __str__(self):
        return f"{self.item} ← {self.system}"


class StudyShare(models.Model):
    """A study's owner lets a named researcher see it (viewer) or also change it (editor).
    backend/studies/access.py is the one place that reads these rows."""

    class Role(models.TextChoices):
        VIEWER = "viewer", "Viewer (pages, results, exports)"
        EDITOR = "editor", "Editor (also edit, import, publish, review)"

    study = models.ForeignKey(Study, on_delete=models.CASCADE, related_name="shares")
    user = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.CASCADE, related_name="study_shares")
    role = models.CharField(max_length=10, choices=Role.choices, default=Role.VIEWER)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["user__username"]
        constraints = [models.UniqueConstraint(fields=["study", "user"], name="one_share_per_user")]

    def __str__(self):
        return f"{self.study.slug} → {self.user} ({self.role})"
