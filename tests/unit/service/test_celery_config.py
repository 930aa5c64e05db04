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
    assert routes["worker.generate"] == {"queue": "batch"} and routes["generation.store_batch"] == {"queue": "web"}
    assert routes["demo.generate"] == {"queue": "interactive"} and routes["worker.render_preview"] == {"queue": "render"}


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


def test_every_registered_task_has_a_route_to_its_work_class():
    """Both apps' tasks (the worker's and the backend's) are routed by their real names."""
    from backend.celery import app as web_app
    from worker import celery_config
    from worker.celery_app import app as model_app

    model_app.loader.import_default_modules()
    web_app.loader.import_default_modules()
    tasks = {n: t for a in (model_app, web_app) for n, t in a.tasks.items() if not n.startswith("celery.")}
    names = set(tasks)
    assert names == set(celery_config.ROUTES), names ^ set(celery_config.ROUTES)
    web = {n for n, t in tasks.items() if t.__module__.startswith("backend.")}  # Django-side tasks
    assert all(celery_config.ROUTES[n]["queue"] == "web" for n in web)
    assert all(celery_config.ROUTES[n]["queue"] in celery_config.MODEL_QUEUES for n in names - web)
