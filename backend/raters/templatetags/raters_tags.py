"""Template helpers of the rater pages.

{% motion_player clip %} / {% motion_player clip label %} render the player markup contract
(backend/studies/player_markup.py), which frontend/rater.js mounts the three.js player on.
"""
from django import template

from backend.studies import player_markup

register = template.Library()


@register.simple_tag
def motion_player(clip, label=None):
    return player_markup.motion_player(clip, label)
