from django.urls import path

from backend.generation import views

app_name = "generation"
urlpatterns = [
    path("studies/<slug:slug>/generate/", views.study_generate, name="study_generate"),
    path("jobs/<uuid:uid>.json", views.job_json, name="job_json"),
    path("jobs/<uuid:uid>/retry/", views.job_retry, name="job_retry"),
]
