from django.urls import path

from backend.demo import api_views, views

app_name = "demo"
urlpatterns = [
    path("", views.demo_page, name="demo"),
    path("r/<uuid:uid>/", views.result_page, name="result"),
    path("variants/", views.variants_page, name="variants"),
    path("tokens/", views.tokens_page, name="tokens"),
    path("tokens/<uuid:uid>/<int:code>.mclip", views.token_clip, name="token-clip"),
    path("m/<uuid:uid>.<str:fmt>", views.download, name="download"),
    path("m/<uuid:uid>/render", views.render_preview, name="render"),
    path("api/generate", api_views.generate, name="api-generate"),
    path("api/describe", api_views.describe, name="api-describe"),
    path("api/r/<uuid:uid>", api_views.result, name="api-result"),
    path("api/health", api_views.health, name="api-health"),
]
