from django.urls import path

from backend.studies import clip_views

app_name = "clips"
urlpatterns = [
    path("<uuid:uid>.mclip", clip_views.clip_data, name="clip"),
    path("<uuid:uid>.mp4", clip_views.clip_video, name="video"),
    path("<uuid:uid>.png", clip_views.clip_poster, name="poster"),
    path("<uuid:uid>/view", clip_views.clip_page, name="view"),
    path("<uuid:uid>/preview", clip_views.preview_status, name="preview"),
    path("<uuid:uid>/preview/render", clip_views.preview_request, name="preview-render"),
]
