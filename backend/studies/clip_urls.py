from django.urls import path

app_name = "clips"
urlpatterns: list = []
