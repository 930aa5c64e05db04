"""Write frontend/src/generated/skeletons.json (skeleton chains and the shared look) for the player.

    python -m worker.render.export_frontend
"""
import json
from pathlib import Path

from worker.render.style import frontend_data

TARGET = Path(__file__).resolve().parents[2] / "frontend" / "src" / "generated" / "skeletons.json"


def render_json() -> str:
    return json.dumps(frontend_data(), indent=1) + "\n"


if __name__ == "__main__":
    TARGET.parent.mkdir(parents=True, exist_ok=True)
    TARGET.write_text(render_json())
    print(f"wrote {TARGET}")
