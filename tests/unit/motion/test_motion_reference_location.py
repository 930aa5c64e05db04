from pathlib import Path

from worker.motion import conformance


def test_reference_dir_env_override(monkeypatch, tmp_path):
    monkeypatch.setenv("MOTIONEVAL_REFERENCE", str(tmp_path))
    assert conformance.humanml3d_dir() == tmp_path / "humanml3d"
    assert conformance.main([str(tmp_path)]) == 2  # absent folder: a clear message, no crash
    monkeypatch.delenv("MOTIONEVAL_REFERENCE")
    assert conformance.reference_dir() == (Path(conformance.REPO_ROOT) / ".." / "shared" / "reference").resolve()
