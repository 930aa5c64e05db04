from django.contrib import admin
from django.contrib.auth import views as auth_views
from django.urls import include, path

from backend.studies import views as study_views

urlpatterns = [
    path("", study_views.home, name="home"),
    path("admin/", admin.site.urls),
    path("accounts/login/", auth_views.LoginView.as_view(), name="login"),
    path("accounts/logout/", auth_views.LogoutView.as_view(), name="logout"),
    path("studies/", include("backend.studies.urls")),
    path("studies/<slug:slug>/work/", include("backend.raters.review_urls")),
    path("r/", include("backend.raters.urls")),
    path("results/", include("backend.results.urls")),
    path("clips/", include("backend.studies.clip_urls")),
]
