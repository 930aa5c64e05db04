#!/usr/bin/env bash
# Runs the whole platform on the embedded default: SQLite, a local Redis, one model worker,
# one web-queue worker, gunicorn on http://127.0.0.1:8000 with a seeded example study.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export REDIS_URL=${REDIS_URL:-$(scripts/redis.sh)}
export CELERY_RESULT_BACKEND=${CELERY_RESULT_BACKEND:-$REDIS_URL}
.venv/bin/python manage.py seed_demo
pids=()
cleanup() { kill "${pids[@]}" 2>/dev/null || true; wait 2>/dev/null || true; }
trap cleanup EXIT INT TERM
inst=${MOTIONEVAL_INSTALLATION:-motioneval}
.venv/bin/celery -A worker.celery_app worker -Q models -c 1 -n "models-$inst@%h" --loglevel=INFO & pids+=($!)
.venv/bin/celery -A backend.celery worker -Q web -c 1 -n "web-$inst@%h" --loglevel=INFO & pids+=($!)
# The built-in systems are whatever checkpoints the model worker reports (the demo models by default).
.venv/bin/python manage.py register_builtin_systems --wait 120 &
base="http://${HOST:-127.0.0.1}:${PORT:-8000}"
echo "MotionEval: $base/  researchers: $base/studies/  raters of the example study: $base/r/demo-captions/"
echo "(Redis: $REDIS_URL; health: $base/health/; stays in the foreground, Ctrl-C stops everything)"
.venv/bin/gunicorn backend.wsgi --bind "${HOST:-127.0.0.1}:${PORT:-8000}" --workers 2 --threads 4 --access-logfile - & pids+=($!)
wait -n
