from django.apps import AppConfig


class RatersConfig(AppConfig):
    name = "backend.raters"
    label = "raters"
    verbose_name = "Raters and their work"

    def ready(self):
        # The studies app decides who may fetch a clip but may not import this app: it asks this one whether the
        # session's rater holds a task showing the clip (backend/studies/access.py, clip_audience).
        from backend.raters.assignments import holds_clip
        from backend.studies import access

        access.register_rater_check(holds_clip)
