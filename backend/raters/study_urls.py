from django.urls import path

from backend.raters import study_views as views

app_name = "rating"
urlpatterns = [
    path("publish/", views.study_publish, name="publish"),
    path("progress/", views.study_progress_page, name="progress"),
    path("progress.json", views.study_progress_json, name="progress_json"),
]
