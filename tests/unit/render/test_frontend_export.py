"""The player's skeleton table and look come from Python (one source of truth); the committed JSON
must match what the exporter writes today."""
import json

from worker.motion.skeleton import HUMANML3D, KIT
from worker.render import export_frontend
from worker.render.style import bones


def test_committed_json_is_current():
    committed = export_frontend.TARGET.read_text()
    assert committed == export_frontend.render_json(), (
        "frontend/src/generated/skeletons.json is stale: run `python -m worker.render.export_frontend`")


def test_chains_and_sides():
    data = json.loads(export_frontend.render_json())["skeletons"]
    assert data["humanml3d"]["kinematic_chain"] == [[0, 2, 5, 8, 11], [0, 1, 4, 7, 10], [0, 3, 6, 9, 12, 15],
                                                    [9, 14, 17, 19, 21], [9, 13, 16, 18, 20]]
    assert data["kit"]["kinematic_chain"] == [[0, 11, 12, 13, 14, 15], [0, 16, 17, 18, 19, 20], [0, 1, 2, 3, 4],
                                              [3, 5, 6, 7], [3, 8, 9, 10]]
    for sk in (HUMANML3D, KIT):
        table = data[sk.name]
        assert len(table["bones"]) == sk.n_joints - 1
        # mirrored joints sit on opposite sides; joints that mirror to themselves are in the centre
        for j, m in enumerate(sk.mirror):
            side, other = table["joint_sides"][j], table["joint_sides"][m]
            assert (side == "centre") == (m == j)
            assert {side, other} in ({"centre"}, {"left", "right"})
    assert [b for b in bones(HUMANML3D) if b[1] == 21] == [(19, 21, "right")]
    assert [b for b in bones(KIT) if b[1] == 20] == [(19, 20, "left")]
