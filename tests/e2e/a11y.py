"""Accessibility checks used by the browser tests: axe-core (npm, injected into the page under test) and the
Nu Html Checker (npm's vnu-jar, run with the machine's Java) on the HTML exactly as the server sent it."""
import json
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
AXE = ROOT / "frontend" / "node_modules" / "axe-core" / "axe.min.js"
VNU = ROOT / "frontend" / "node_modules" / "vnu-jar" / "build" / "dist" / "vnu.jar"
# WCAG 2.1 A and AA, as the issue asks; best-practice rules are reported by axe but not required here.
AXE_TAGS = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa"]


def axe_violations(page, state: str) -> list[str]:
    """Run axe-core on the page as it is now; returns one readable line per violating node."""
    if not page.evaluate("typeof window.axe !== 'undefined'"):
        page.add_script_tag(path=str(AXE))
    result = page.evaluate("tags => axe.run(document, {runOnly: {type: 'tag', values: tags}})", AXE_TAGS)
    return [f"{state}: {v['id']} ({v['impact']}) {v['help']} at {n['target']}: {n['failureSummary']}"
            for v in result["violations"] for n in v["nodes"]]


def vnu_errors(pages: dict[str, str], workdir: Path) -> list[str]:
    """Validate served HTML documents {name: html} in one Java run; returns 'name:line: message' per error."""
    java = shutil.which("java")
    if java is None or not VNU.exists():
        raise RuntimeError("the Nu Html Checker needs Java 17+ and frontend/node_modules/vnu-jar (npm ci)")
    files = []
    for name, html in pages.items():
        path = workdir / f"{name}.html"
        path.write_text(html, encoding="utf-8")
        files.append(str(path))
    out = subprocess.run([java, "-jar", str(VNU), "--format", "json", "--exit-zero-always", "--stdout", *files],
                         check=False, capture_output=True, text=True, timeout=300)
    if not out.stdout.strip():
        raise RuntimeError(f"the Nu Html Checker did not run: {out.stderr.strip()[-500:]}")
    messages = json.loads(out.stdout).get("messages", [])
    return [f"{Path(m.get('url', '')).stem}:{m.get('lastLine', '?')}: {m['message']} [{m.get('extract', '').strip()}]"
            for m in messages if m.get("type") == "error"]
