from django.shortcuts import redirect


def home(request):
    """Researchers land on their studies; everyone else on the login page."""
    return redirect("studies:list")
