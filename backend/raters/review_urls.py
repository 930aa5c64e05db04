from django.urls import path

from backend.raters import review_views as views

app_name = "review"
urlpatterns = [
    path("", views.assignment_list, name="list"),
    path("<int:pk>/", views.assignment_detail, name="assignment"),
    path("<int:pk>/review/", views.review_assignment, name="review_assignment"),
    path("task/<int:pk>/review/", views.review_task, name="review_task"),
]
