#!/usr/bin/env bash
# Runs the whole platform on the embedded default: SQLite, a local Redis, one worker process per work class
# (interactive: the demo; batch: study generation; render: previews; web: storing and aggregation) and gunicorn
# on http://127.0.0.1:8000 with a seeded example study. It serves until Ctrl-C; if any of those processes dies,
# it stops the rest and exits non-zero, naming the process and its log.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export REDIS_URL=${REDIS_URL:-$(scripts/redis.sh)}
export CELERY_RESULT_BACKEND=${CELERY_RESULT_BACKEND:-$REDIS_URL}
.venv/bin/python manage.py seed_example_study
.venv/bin/python manage.py prepare_demo
logs=${MOTIONEVAL_LOG_DIR:-var/log}
mkdir -p "$logs"
declare -A names=()
pids=()
others=()  # one-off steps: stopped with the rest, not watched
cleanup() { kill "${pids[@]}" "${others[@]}" 2>/dev/null || true; wait 2>/dev/null || true; }
trap cleanup EXIT
trap 'exit 130' INT TERM
inst=${MOTIONEVAL_INSTALLATION:-motioneval}
# start NAME LOG COMMAND...: a long-running process whose output goes to the terminal and to its log.
start() {
  local name=$1 log=$2; shift 2
  "$@" > >(tee -a "$log") 2>&1 &
  pids+=($!); names[$!]="$name (log: $log)"
}
# Torch threads per model process: the classes share the cores, and one sample's model time is small.
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} MKL_NUM_THREADS=${MKL_NUM_THREADS:-1}
# Own processes keep a visitor's request from queueing behind a batch or a render; CPU priority keeps it from
# waiting for the cores they are using (batch and render run niced, so the visitor and the web side go first).
declare -A nice_of=([interactive]=0 [batch]=10 [render]=15)
for class in interactive batch render; do
  start "the $class worker" "$logs/$class.log" nice -n "${nice_of[$class]}" \
    .venv/bin/celery -A worker.celery_app worker -Q "$class" -c 1 -n "$class-$inst@%h" --loglevel=INFO
done
start "the web worker" "$logs/web.log" \
  .venv/bin/celery -A backend.celery worker -Q web -c 2 -n "web-$inst@%h" --loglevel=INFO
base="http://${HOST:-127.0.0.1}:${PORT:-8000}"
start "gunicorn" "$logs/gunicorn.log" \
  .venv/bin/gunicorn backend.wsgi --bind "${HOST:-127.0.0.1}:${PORT:-8000}" --workers 2 --threads 4 --access-logfile -
# The built-in systems are whatever checkpoints the batch worker reports (the demo models by default). A
# one-off step, so it is not among the processes watched below.
.venv/bin/python manage.py register_builtin_systems --wait 120 & others+=($!)
echo "MotionEval: $base/  researchers: $base/studies/  raters of the example study: $base/r/demo-captions/"
echo "(Redis: $REDIS_URL; health: $base/health/; logs: $logs/; stays in the foreground, Ctrl-C stops everything)"
set +e
wait -n -p died "${pids[@]}"
code=$?
set -e
echo "make run: ${names[$died]:-a process} exited with status $code; stopping the others." >&2
exit $(( code == 0 ? 1 : code ))
