from django.urls import path

from backend.results import planning, views

app_name = "results"
urlpatterns = [
    path("<slug:slug>/", views.results_page, name="detail"),
    path("<slug:slug>/compute/", views.compute, name="compute"),
    path("<slug:slug>/progress/", views.progress, name="progress"),
    path("<slug:slug>/figures/<str:name>.<str:fmt>", views.figure, name="figure"),
    path("<slug:slug>/export/<str:name>", views.export, name="export"),
    path("<slug:slug>/metrics/", views.upload_metrics, name="metrics_upload"),
    path("<slug:slug>/metrics/delete/", views.delete_metric, name="metrics_delete"),
    path("<slug:slug>/planner/", planning.planner_page, name="planner"),
]
