"""Fixtures of the e2e layer: Debian's Chromium with WebGL on SwiftShader, screenshots, media in a
temporary folder, and the researcher account (logged in through a session cookie when a test needs it)."""
from pathlib import Path

import pytest
from django.conf import settings
from django.test import Client
from playwright.sync_api import expect

from tests.fixtures import accounts

SCREENSHOTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args):
    return {
        **browser_type_launch_args,
        "executable_path": "/usr/bin/chromium",
        "args": ["--disable-quic", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
    }


@pytest.fixture(scope="session")
def browser_context_args(browser_context_args):
    """Playwright's string predicates (page.wait_for_function("…")) are evaluated with eval() in the page,
    which the site's Content-Security-Policy forbids; the layer's tests bypass it. tests/e2e/test_csp.py
    runs the pages under the real policy."""
    return {**browser_context_args, "bypass_csp": True}


@pytest.fixture
def screenshot(page):
    """screenshot("name") saves artifacts/screenshots/name.png (kept by CI)."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)

    def take(name: str, **kwargs):
        path = SCREENSHOTS / f"{name}.png"
        page.screenshot(path=str(path), **kwargs)
        return path

    return take


@pytest.fixture
def researcher(db):
    return accounts.researcher()


@pytest.fixture
def researcher_cookie(researcher, live_server) -> dict:
    """The researcher's session cookie for the live server (page.context.add_cookies([it]))."""
    c = Client()
    c.force_login(researcher)
    return {"name": settings.SESSION_COOKIE_NAME, "value": c.cookies[settings.SESSION_COOKIE_NAME].value,
            "url": live_server.url}


def pytest_collection_modifyitems(items):
    for item in items:
        if "tests/e2e/" in str(item.fspath):
            item.add_marker(pytest.mark.e2e)


def log_in(page, base):
    """Log in through the login form as the researcher (the `researcher` fixture's account)."""
    page.goto(f"{base}/studies/")
    page.fill("#id_username", accounts.RESEARCHER)
    page.fill("#id_password", accounts.RESEARCHER_PASSWORD)
    page.keyboard.press("Enter")
    expect(page).to_have_url(f"{base}/studies/")
