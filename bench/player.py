"""Player benchmark in headless Chromium (WebGL on SwiftShader, no GPU), plus the clip-size figures.

    .venv/bin/python bench/player.py [--seconds 6] [--repeat N] [--parts] [--baseline-rev REV | --compare-bundle DIR]

Needs the built bundle (npm run build). Prints the achieved display rate (rAF ticks/s) and drawn
frames/s for 1 player and for a 6-player synchronised grid, as ratios against a blank page's rAF rate
measured in the same run, whether the clock kept the clip's 20 fps, and the .mclip size against JSON.
Each figure is printed with the machine's 1-minute load average taken just before it (software WebGL
competes with every other process for the CPU), and with the CPU time Chromium's processes spent per
drawn frame, which depends far less on what else the machine runs than the frame rate does.
`--baseline-rev REV` builds the frontend as it was at a git revision (into a temporary folder, with this
checkout's node_modules) and measures it in the same run, interleaved, so the two are compared under the
same load, with the ratios printed; `--compare-bundle DIR` does the same with a build already made.
`--parts` adds where the drawing time goes: each part of the views (floor, grid, figure, shadow) drawn
alone and timed to the GPU's finish, in the page.
"""
import argparse
import gzip
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from worker.motion import clip_format
from worker.render.synthetic import walking_figure

BUILD = ROOT / "backend" / "static" / "frontend"
ORIGIN = "http://bench.test"
# the players' test hooks; builds before frontend/src/hooks.js (a --baseline-rev) had a bare global
PLAYERS = "(window.motionEvalHooks?.players ?? window.__motionPlayers)"
ARGS = ["--disable-quic", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def sizes() -> dict:
    joints = walking_figure("humanml3d", 196, speed=0.6)
    binary = clip_format.encode(joints, "humanml3d", 20)
    as_json = json.dumps(joints.astype(float).tolist()).encode()
    as_json_mm = json.dumps(joints.astype(float).round(3).tolist()).encode()
    return {"binary": len(binary), "json": len(as_json), "json_mm": len(as_json_mm),
            "binary_gz": len(gzip.compress(binary)), "json_gz": len(gzip.compress(as_json)),
            "json_mm_gz": len(gzip.compress(as_json_mm))}


def build_at(rev: str) -> Path:
    """The frontend bundle as it was at git revision `rev`, built into a temporary folder."""
    tmp = Path(tempfile.mkdtemp(prefix="player-baseline-"))
    archive = subprocess.run(["git", "archive", rev, "frontend"], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
    (tmp / "frontend" / "node_modules").symlink_to(ROOT / "frontend" / "node_modules")
    subprocess.run(["npx", "vite", "build", "--logLevel", "error"], cwd=tmp / "frontend", check=True)
    return tmp / "backend" / "static" / "frontend"  # where its vite.config.js writes, relative to itself


def page_html(body: str) -> str:
    return (f'<!doctype html><html><head><meta charset="utf-8"></head><body style="margin:0;width:960px">{body}'
            f'<script type="module" src="/static/frontend/rater.js"></script></body></html>')


def browser_cpu_s() -> float:
    """CPU seconds used so far by this process's Chromium descendants (browser, GPU, renderer)."""
    total = 0.0
    for p in psutil.Process().children(recursive=True):
        try:
            if "chrom" in p.name().lower():
                t = p.cpu_times()
                total += t.user + t.system
        except psutil.NoSuchProcess:
            pass
    return total


# Where a frame's draw time goes: each part of every view drawn alone (lights kept), timed from draw() to a
# one-pixel readPixels, which waits for the GPU process (SwiftShader) to finish; medians of 25, interleaved.
# The part names cover this build and the instanced-mesh builds before it.
PARTS_JS = """() => {
  const c = (window.motionEvalHooks?.players ?? window.__motionPlayers)[0].controller;
  c.pause();
  const views = c.surface.views, gl = c.surface.renderer.getContext(), px = new Uint8Array(4);
  const figure = (v) => v.figure ? [v.figure.mesh] : [v.joints, v.boneMesh];
  const shadow = (v) => [v.shadow ? v.shadow.mesh : v.blobs];
  const parts = {
    floor: (v, o) => o.isMesh && !o.isInstancedMesh && !figure(v).includes(o) && !shadow(v).includes(o),
    grid: (v, o) => !!o.isLineSegments, figure: (v, o) => figure(v).includes(o), shadow: (v, o) => shadow(v).includes(o),
  };
  const shown = views.map((v) => v.scene.children.map((o) => o.visible));
  const only = (names) => views.forEach((v, i) => v.scene.children.forEach((o, j) => {
    o.visible = names === null ? shown[i][j] : o.isLight || o.type === "Object3D" || names.some((n) => parts[n](v, o));
  }));
  const configs = { all: null, "clear only": [], ...Object.fromEntries(Object.keys(parts).map((n) => [n, [n]])) };
  const times = Object.fromEntries(Object.keys(configs).map((k) => [k, []]));
  for (let rep = 0; rep < 25; rep++) for (const [name, names] of Object.entries(configs)) {
    only(names);
    c.surface.draw(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    const t0 = performance.now();
    c.surface.draw(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    times[name].push(performance.now() - t0);
  }
  only(null);
  const median = (a) => a.sort((x, y) => x - y)[a.length >> 1];
  return Object.fromEntries(Object.entries(times).map(([k, a]) => [k, median(a)]));
}"""


def measure(pw, body: str, seconds: float, n_players: int, build: Path = BUILD, parts: bool = False) -> dict:
    clip = clip_format.encode(walking_figure("humanml3d", 2000, speed=0.6), "humanml3d", 20)
    browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
    try:
        page = browser.new_page(viewport={"width": 960, "height": 720})

        def handle(route):
            path = route.request.url[len(ORIGIN):]
            if path.startswith("/static/frontend/"):
                return route.fulfill(path=str(build / path.rsplit("/", 1)[1]), content_type="text/javascript")
            if path.endswith(".mclip"):
                return route.fulfill(body=clip, content_type=clip_format.MEDIA_TYPE)
            return route.fulfill(body=page_html(body), content_type="text/html")

        page.route(f"{ORIGIN}/**", handle)
        load_before = os.getloadavg()[0]
        page.goto(f"{ORIGIN}/page")
        if n_players:
            page.wait_for_function(f"({PLAYERS})?.length === {n_players} && "
                                   f"({PLAYERS}).every(p => p.state.ready)", timeout=30000)
        page.wait_for_timeout(1500)  # shader compile and first frames
        cpu0 = browser_cpu_s()
        result = page.evaluate("""async (seconds) => {
            const players = """ + PLAYERS + """;
            const p = players?.[0];
            let rafs = 0, t0 = performance.now();
            const pos = () => p ? p.controller.clock.position(performance.now()) : 0;
            const f0 = pos(), r0 = p ? p.state.renders : 0;
            await new Promise((done) => { const step = (t) => { rafs++; if (t - t0 < seconds * 1000) requestAnimationFrame(step); else done(); }; requestAnimationFrame(step); });
            const dt = (performance.now() - t0) / 1000;
            return { raf_per_s: rafs / dt, drawn_per_s: p ? (p.state.renders - r0) / dt : 0,
                     clip_frames_per_s: p ? (pos() - f0) / dt : 0,
                     spread: p ? Math.max(...players.map(q => q.frame)) - Math.min(...players.map(q => q.frame)) : 0 };
        }""", seconds)
        cpu = browser_cpu_s() - cpu0
        frames = result["drawn_per_s"] * seconds or result["raf_per_s"] * seconds
        if parts and n_players:
            result["parts_ms"] = page.evaluate(PARTS_JS)
        return {**result, "load": load_before, "cpu_ms_per_frame": 1000 * cpu / max(frames, 1)}
    finally:
        browser.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--compare-bundle", help="a folder holding another build's rater.js, measured in the same run")
    ap.add_argument("--baseline-rev", help="build the frontend at this git revision and measure it in the same run")
    ap.add_argument("--repeat", type=int, default=1, help="measure each build this many times")
    ap.add_argument("--parts", action="store_true", help="also time each part of a frame's drawing in the page")
    args = ap.parse_args()
    s = sizes()
    print("clip size, 196-frame HumanML3D clip (22 joints):")
    print(f"  .mclip binary      {s['binary']:>8,} B   (gzip {s['binary_gz']:,} B)")
    print(f"  JSON, float repr   {s['json']:>8,} B   (gzip {s['json_gz']:,} B)   binary/JSON = {s['binary'] / s['json']:.3f}")
    print(f"  JSON, rounded mm   {s['json_mm']:>8,} B   (gzip {s['json_mm_gz']:,} B)   binary/JSON = {s['binary'] / s['json_mm']:.3f}")
    if not (BUILD / "rater.js").exists():
        sys.exit("backend/static/frontend/rater.js is missing: run `npm run build` in frontend/ first")
    from playwright.sync_api import sync_playwright

    one = '<div style="width:640px"><div class="motion-player" data-clip-url="/c.mclip"></div></div>'
    grid = '<div class="motion-grid" data-sync>' + "".join(
        f'<div class="motion-player" data-label="{k}" data-clip-url="/c.mclip"></div>' for k in range(6)) + "</div>"
    builds = [("this build", BUILD)]
    if args.baseline_rev:
        builds.append((f"baseline (frontend at {args.baseline_rev})", build_at(args.baseline_rev)))
    elif args.compare_bundle:
        builds.append((f"compared ({args.compare_bundle})", Path(args.compare_bundle)))
    runs = {}
    with sync_playwright() as pw:
        blank = measure(pw, "<p>blank</p>", args.seconds, 0)
        for _ in range(args.repeat):
            for label, build in builds:  # interleaved, so both see the same load
                runs.setdefault(label, []).append((measure(pw, one, args.seconds, 1, build, args.parts),
                                                   measure(pw, grid, args.seconds, 6, build, args.parts)))
    base = blank["raf_per_s"]
    print(f"headless Chromium, SwiftShader WebGL, {args.seconds:g} s each; baseline: blank page rAF {base:.1f}/s "
          f"(CPU {blank['cpu_ms_per_frame']:.1f} ms per rAF tick, load average {blank['load']:.1f})")
    for label, results in runs.items():
        print(f" {label}:")
        for single, six in results:
            for name, r in (("1 player (640x480)", single), ("6 synced players (~300x225 each)", six)):
                print(f"  {name:<34} rAF {r['raf_per_s']:5.1f}/s ({r['raf_per_s'] / base:.2f}x baseline), "
                      f"drawn {r['drawn_per_s']:5.1f} frames/s, clock {r['clip_frames_per_s']:5.2f} clip frames/s "
                      f"(target 20), spread {r['spread']} frame(s), CPU {r['cpu_ms_per_frame']:4.1f} ms/frame, "
                      f"load average {r['load']:.1f}")
                if "parts_ms" in r:
                    print("    draw + GPU sync, ms (median): " + ", ".join(f"{k} {v:.1f}" for k, v in r["parts_ms"].items()))
    if len(runs) == 2:
        (_, mine), (label, theirs) = runs.items()
        for k, name in enumerate(("1 player", "6 synced players")):
            drawn = sum(r[k]["drawn_per_s"] for r in mine) / sum(r[k]["drawn_per_s"] for r in theirs)
            cpu = sum(r[k]["cpu_ms_per_frame"] for r in theirs) / sum(r[k]["cpu_ms_per_frame"] for r in mine)
            print(f" this build / {label}, {name}: drawn frames/s {drawn:.2f}x, CPU per frame {1 / cpu:.2f}x "
                  f"({cpu:.2f}x less)")


if __name__ == "__main__":
    main()
