"""Celery settings from the environment (worker/celery_config.py), shared by both apps."""
import importlib

import pytest


def load(monkeypatch, **env):
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    from worker import celery_config

    return importlib.reload(celery_config)


def test_json_only_late_acks_limits_and_prefetch(monkeypatch):
    cfg = load(monkeypatch).settings("batch")
    assert cfg["accept_content"] == ["json"] and cfg["result_accept_content"] == ["json"]
    assert cfg["task_serializer"] == cfg["result_serializer"] == "json"
    assert cfg["task_acks_late"] and cfg["task_reject_on_worker_lost"]
    assert cfg["task_soft_time_limit"] < cfg["task_time_limit"] < cfg["broker_transport_options"]["visibility_timeout"]
    assert cfg["worker_prefetch_multiplier"] == 1
    routes = cfg["task_routes"]
    assert routes["worker.*"] == {"queue": "batch"} and routes["generation.*"] == {"queue": "web"}
    assert routes["demo.*"] == {"queue": "interactive"} and routes["worker.render_preview"] == {"queue": "render"}


def test_two_installations_on_one_redis_do_not_share_keys_or_exchanges(monkeypatch):
    a = load(monkeypatch, MOTIONEVAL_INSTALLATION="lab-a").settings("batch")
    b = load(monkeypatch, MOTIONEVAL_INSTALLATION="lab-b").settings("batch")
    assert a["broker_transport_options"]["global_keyprefix"] == "lab-a:"
    assert b["result_backend_transport_options"]["global_keyprefix"] == "lab-b:"
    assert a["control_exchange"] != b["control_exchange"] and a["event_exchange"] != b["event_exchange"]
    monkeypatch.delenv("MOTIONEVAL_INSTALLATION")
    load(monkeypatch)


def test_inconsistent_limits_are_refused_with_the_variables(monkeypatch):
    mod = load(monkeypatch, MOTIONEVAL_TASK_SOFT_LIMIT="100", MOTIONEVAL_TASK_HARD_LIMIT="50")
    with pytest.raises(ValueError, match="MOTIONEVAL_TASK_SOFT_LIMIT"):
        mod.settings("batch")
    monkeypatch.setenv("MOTIONEVAL_TASK_HARD_LIMIT", "abc")
    with pytest.raises(ValueError, match="must be a number"):
        mod.settings("batch")


@pytest.mark.parametrize("env", [{}, {"MOTIONEVAL_INSTALLATION": "lab-b", "MOTIONEVAL_TASK_SOFT_LIMIT": "30",
                                      "REDIS_URL": "redis://h:1/3", "MOTIONEVAL_VISIBILITY_TIMEOUT": "500"}])
def test_the_backend_and_the_workers_use_the_same_settings(monkeypatch, env):
    from backend import celery_settings

    worker_side = load(monkeypatch, **env)
    backend_side = importlib.reload(celery_settings)
    for queue in ("interactive", "batch", "render", "web"):
        assert backend_side.settings(queue) == worker_side.settings(queue)
    for k in env:
        monkeypatch.delenv(k)
    importlib.reload(celery_settings)
    load(monkeypatch)
