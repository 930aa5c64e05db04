from django.apps import AppConfig


class GenerationConfig(AppConfig):
    name = "backend.generation"
    label = "generation"
    verbose_name = "Generation"
