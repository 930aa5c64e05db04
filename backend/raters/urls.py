from django.urls import path

app_name = "raters"
urlpatterns: list = []
