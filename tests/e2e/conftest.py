"""Playwright set-up for every e2e test: Debian's Chromium with WebGL on SwiftShader."""
from pathlib import Path

import pytest

SCREENSHOTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args):
    return {
        **browser_type_launch_args,
        "executable_path": "/usr/bin/chromium",
        "args": ["--disable-quic", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
    }


@pytest.fixture
def screenshot(page):
    """screenshot("name") saves artifacts/screenshots/name.png (kept by CI)."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)

    def take(name: str, **kwargs):
        path = SCREENSHOTS / f"{name}.png"
        page.screenshot(path=str(path), **kwargs)
        return path

    return take


def pytest_collection_modifyitems(items):
    for item in items:
        if "tests/e2e/" in str(item.fspath):
            item.add_marker(pytest.mark.e2e)
