from django.apps import AppConfig


class RatersConfig(AppConfig):
    name = "backend.raters"
    label = "raters"
    verbose_name = "Raters and their work"
