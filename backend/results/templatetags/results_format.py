"""Number formatting for the results page: None (and any NaN that slipped through) shows as an em dash."""
import math

from django import template

register = template.Library()
DASH = "—"


def _num(v):
    if v is None or isinstance(v, bool):
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


@register.filter
def num(v, digits=2):
    f = _num(v)
    return DASH if f is None else f"{f:.{int(digits)}f}"


@register.filter
def pct(v, digits=1):
    f = _num(v)
    return DASH if f is None else f"{100 * f:.{int(digits)}f}%"


def _interval(pair, digits, scale=1.0, suffix=""):
    if not pair or len(pair) != 2:
        return ""
    lo, hi = _num(pair[0]), _num(pair[1])
    if lo is None or hi is None:
        return "no CI"
    return f"[{scale * lo:.{int(digits)}f}, {scale * hi:.{int(digits)}f}]{suffix}"


@register.filter
def ci(pair, digits=2):
    return _interval(pair, digits)


@register.filter
def pct_ci(pair, digits=1):
    return _interval(pair, digits, scale=100, suffix="%")


@register.filter
def pval(v):
    f = _num(v)
    if f is None:
        return DASH
    return "< 0.001" if f < 0.001 else f"{f:.3f}"


@register.filter
def signed(v, digits=2):
    f = _num(v)
    return DASH if f is None else f"{f:+.{int(digits)}f}"


@register.filter
def seconds(v):
    f = _num(v)
    if f is None:
        return DASH
    return f"{f:.0f} s" if f < 120 else f"{f / 60:.1f} min"
