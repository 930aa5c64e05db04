from django.contrib import admin
from django.contrib.auth import views as auth_views
from django.urls import include, path

from backend.demo import views as demo_views
from backend.generation import health as health_views

urlpatterns = [
    path("", demo_views.landing, name="home"),
    path("demo/", include("backend.demo.urls")),
    path("docs/", demo_views.docs, name="docs"),
    path("docs/<str:name>", demo_views.docs, name="doc"),
    path("admin/", admin.site.urls),
    path("accounts/login/", auth_views.LoginView.as_view(), name="login"),
    path("accounts/logout/", auth_views.LogoutView.as_view(), name="logout"),
    path("studies/", include("backend.studies.urls")),
    path("studies/<slug:slug>/", include("backend.raters.study_urls")),
    path("studies/<slug:slug>/work/", include("backend.raters.review_urls")),
    path("r/", include("backend.raters.urls")),
    path("results/", include("backend.results.urls")),
    path("clips/", include("backend.studies.clip_urls")),
    path("generation/", include("backend.generation.urls")),
    path("health/", health_views.health, name="health"),
    path("health.json", health_views.health, {"fmt": "json"}, name="health_json"),
]
