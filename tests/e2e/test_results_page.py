"""The results page of a seeded, finished study in Chromium: every figure is rendered, downloads work,
and a screenshot goes to artifacts/screenshots (and to docs/img/results.png for docs/results.md)."""
import os
import shutil
from pathlib import Path

from playwright.sync_api import expect

from backend.results.simulated import build_simulated_study

ROOT = Path(__file__).resolve().parents[2]
FIGURES = ["rank_distribution", "mean_rank", "pl_worth", "win_rate", "cd_diagram", "agreement", "position_bias",
           "metric_agreement"]


def test_results_page_renders_every_figure(live_server, page, screenshot, researcher, researcher_cookie, settings):
    settings.RESULTS_BOOTSTRAP = 1000
    build_simulated_study(researcher, slug="tm2t-captions", n_items=20, raters_per_item=3, seed=7,
                     title="TM2T caption ranking (simulated)")
    page.context.add_cookies([researcher_cookie])
    page.set_viewport_size({"width": 1280, "height": 1800})
    page.goto(f"{live_server.url}/results/tm2t-captions/", timeout=120_000)
    expect(page.locator("h1")).to_contain_text("TM2T caption ranking")
    expect(page.locator("#counts")).to_contain_text("60 accepted rankings")
    expect(page.locator("#counts")).to_contain_text("rejected: too fast")
    for name in FIGURES:
        fig = page.locator(f'figure[data-figure="{name}"]')
        expect(fig).to_be_visible()
        svg = fig.locator("svg").first
        box = svg.bounding_box()
        assert box and box["width"] > 300 and box["height"] > 100, name
        assert fig.locator("svg text").count() > 3, name           # real text, i.e. the figure drew
        expect(fig.locator("figcaption")).to_contain_text("rankings" if name != "cd_diagram" else "items")
    expect(page.locator('figure[data-figure="rank_distribution"] svg')).to_contain_text("N = 60 accepted rankings")
    expect(page.locator(".rater-table tbody tr")).to_have_count(15)
    png = page.request.get(f"{live_server.url}/results/tm2t-captions/figures/win_rate.png")
    assert png.ok and png.headers["content-type"] == "image/png"
    assert "nan" not in page.content().lower().replace("nanjing", "")
    shot = screenshot("results_page", full_page=True)
    top = screenshot("results_page_top", clip={"x": 0, "y": 0, "width": 1280, "height": 1800})
    docs = ROOT / "docs" / "img" / "results.png"
    if os.environ.get("MOTIONEVAL_UPDATE_DOCS_IMG") == "1" or not docs.exists():
        docs.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(top, docs)
        from PIL import Image  # the full page is tall: keep the docs copy small (256 colours)

        Image.open(shot).convert("RGB").quantize(256).save(ROOT / "docs" / "img" / "results-full.png", optimize=True)
    assert shot.exists()
