from django.urls import path

from backend.raters import views

app_name = "raters"
urlpatterns = [
    path("<slug:slug>/", views.start, name="start"),
    path("<slug:slug>/consent/", views.consent, name="consent"),
    path("<slug:slug>/next/", views.next_task, name="next"),
    path("<slug:slug>/task/<int:task_id>/", views.task, name="task"),
    path("<slug:slug>/done/", views.done, name="done"),
    path("<slug:slug>/preview/<int:n>/", views.preview_task, name="preview_task"),
]
