from django.urls import path

from backend.studies import views

app_name = "studies"
urlpatterns = [
    path("", views.study_list, name="list"),
    path("new/", views.study_create, name="create"),
    path("<slug:slug>/", views.study_detail, name="detail"),
    path("<slug:slug>/edit/", views.study_edit, name="edit"),
    path("<slug:slug>/close/", views.study_close, name="close"),
    path("<slug:slug>/sharing/", views.study_sharing, name="sharing"),
    path("<slug:slug>/gold/", views.study_gold, name="gold"),
    path("<slug:slug>/merge-duplicates/", views.study_merge_duplicates, name="merge_duplicates"),
    path("<slug:slug>/twin/", views.study_twin, name="twin"),
    path("<slug:slug>/import/", views.study_import, name="import"),
    path("<slug:slug>/import/problems/<str:token>.csv", views.study_import_problems, name="import_problems"),
    path("<slug:slug>/import/confirm/", views.study_import_confirm, name="import_confirm"),
]
