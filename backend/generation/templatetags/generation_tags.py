"""The study page's "Generate candidates" card, owned by the generation app: the studies app's template says
``{% load generation_tags %}{% generation_panel study %}`` and never imports this app (the layers contract in
pyproject.toml keeps it so)."""
from django import template

from backend.generation.views import panel_context

register = template.Library()


@register.inclusion_tag("generation/panel.html", takes_context=True)
def generation_panel(context, study):
    """The card with the page's own context (permissions, counts, CSP nonce, CSRF token) and the generation
    app's: recent jobs, the systems the workers offer, and a message when the broker is away."""
    return {**context.flatten(), **panel_context(study)}
