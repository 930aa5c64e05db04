"""The visitor demo's records: one DemoRequest per distinct request (identical requests share it: that is the
cache), the motions it produced, the corpus clips of the gallery and the token galleries."""
import uuid

from django.db import models

from backend.studies.models import MotionClip


class DemoRequest(models.Model):
    class Kind(models.TextChoices):
        GENERATE = "generate", "Text → motion"
        DESCRIBE = "describe", "Motion → text"
        TOKENS = "tokens", "Token gallery"

    class Status(models.TextChoices):
        QUEUED = "queued", "Queued"
        RUNNING = "running", "Running"
        DONE = "done", "Done"
        FAILED = "failed", "Failed"

    uid = models.UUIDField(default=uuid.uuid4, unique=True, editable=False)  # the permanent, shareable link
    kind = models.CharField(max_length=10, choices=Kind.choices)
    key = models.CharField(max_length=64, db_index=True, help_text="sha256 of the canonical request: the cache key")
    params = models.JSONField(default=dict)
    notices = models.JSONField(default=list, help_text="What the visitor should know (truncation, cropping).")
    visitor = models.CharField(max_length=64, db_index=True, help_text="Salted hash of the visitor's address.")
    status = models.CharField(max_length=10, choices=Status.choices, default=Status.QUEUED, db_index=True)
    job = models.OneToOneField("generation.GenerationJob", null=True, blank=True, on_delete=models.SET_NULL,
                               related_name="demo_request", help_text="The generation job that answers it.")
    result = models.JSONField(default=dict, blank=True)
    error = models.TextField(blank=True)
    source = models.ForeignKey(MotionClip, null=True, blank=True, on_delete=models.SET_NULL, related_name="+",
                               help_text="The clip a describe request captions.")
    created_at = models.DateTimeField(auto_now_add=True, db_index=True)
    finished_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-created_at"]

    def __str__(self):
        return f"{self.get_kind_display()} {self.uid} ({self.status})"

    @property
    def pending(self) -> bool:
        return self.status in (self.Status.QUEUED, self.Status.RUNNING)


class DemoMotion(models.Model):
    request = models.ForeignKey(DemoRequest, on_delete=models.CASCADE, related_name="motions")
    text_index = models.PositiveSmallIntegerField()
    sample_index = models.PositiveSmallIntegerField()
    text = models.TextField()
    clip = models.OneToOneField(MotionClip, on_delete=models.PROTECT, related_name="demo_motion")

    class Meta:
        ordering = ["text_index", "sample_index"]
        constraints = [models.UniqueConstraint(fields=["request", "text_index", "sample_index"],
                                               name="demo_motion_once")]


class GalleryClip(models.Model):
    """A clip of the MotionEval-Synth corpus offered for captioning (and shown on the landing page)."""
    index = models.PositiveIntegerField(unique=True)
    name = models.CharField(max_length=40)
    captions = models.JSONField(default=list, help_text="The corpus's own captions of the clip.")
    clip = models.OneToOneField(MotionClip, on_delete=models.PROTECT, related_name="demo_gallery")

    class Meta:
        ordering = ["index"]


class Upload(models.Model):
    """A motion a visitor uploaded to be described."""
    clip = models.OneToOneField(MotionClip, on_delete=models.PROTECT, related_name="demo_upload")
    filename = models.CharField(max_length=200)
    visitor = models.CharField(max_length=64, db_index=True)
    created_at = models.DateTimeField(auto_now_add=True)
