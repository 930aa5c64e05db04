from django.urls import path

from backend.studies import views

app_name = "studies"
urlpatterns = [
    path("", views.home, name="list"),
]
