import pytest

pytestmark = pytest.mark.integration


def test_real_worker_answers_by_task_name(models_worker):
    assert models_worker.send_task("worker.ping").get(timeout=20) == "pong"


def test_unknown_task_is_a_clear_failure(models_worker):
    from celery.exceptions import NotRegistered

    result = models_worker.send_task("worker.no_such_task")
    with pytest.raises(NotRegistered):
        result.get(timeout=20)
