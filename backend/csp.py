"""Content-Security-Policy for every page: scripts, styles, images and requests from this site only.

The three.js player and the ranking widget are ES modules under /static/ and fetch clips from this site
('self' covers them; WebGL needs no CSP source). The few inline <script> blocks of researcher pages carry
the per-request nonce ({{ csp_nonce }}). Inline style attributes (progress bar widths) stay allowed.
The MTurk-style completion form may post to MTurk's externalSubmit. No page may be framed (as
X-Frame-Options: DENY says too).
"""
import secrets

from django.conf import settings

MTURK = "https://www.mturk.com https://workersandbox.mturk.com"


def policy(nonce: str) -> str:
    return "; ".join([
        "default-src 'self'",
        f"script-src 'self' 'nonce-{nonce}'",
        "style-src 'self' 'unsafe-inline'",
        "img-src 'self' data:",
        "connect-src 'self'",
        "object-src 'none'",
        "base-uri 'self'",
        f"form-action 'self' {MTURK}",
        "frame-ancestors 'none'",
    ])


class ContentSecurityPolicyMiddleware:
    """Sets the header (CSP_REPORT_ONLY: as Content-Security-Policy-Report-Only) and request.csp_nonce."""

    def __init__(self, get_response):
        self.get_response = get_response

    def __call__(self, request):
        request.csp_nonce = secrets.token_urlsafe(16)
        response = self.get_response(request)
        header = "Content-Security-Policy-Report-Only" if getattr(settings, "CSP_REPORT_ONLY", False) else \
            "Content-Security-Policy"
        response.headers.setdefault(header, policy(request.csp_nonce))
        return response


def nonce(request) -> dict:
    """Template context processor: {{ csp_nonce }} for inline <script nonce="...">."""
    return {"csp_nonce": getattr(request, "csp_nonce", "")}
