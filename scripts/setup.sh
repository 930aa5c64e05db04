#!/usr/bin/env bash
# Idempotent set-up from the project's own files: Python venv, pinned deps, frontend build, static files, database.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then "$PY" -m venv .venv; fi
stamp=.venv/.installed-$(cat pyproject.toml requirements.lock | sha256sum | cut -c1-16)
if [ ! -f "$stamp" ]; then
  .venv/bin/pip install -q --upgrade pip
  # requirements.lock pins the whole tree; pyproject pins what we use directly.
  .venv/bin/pip install -q -c requirements.lock -e ".[web,worker,dev]"
  rm -f .venv/.installed-*; touch "$stamp"
fi
if [ -f frontend/package.json ]; then
  ( cd frontend
    lockhash=$(sha256sum package.json package-lock.json 2>/dev/null | sha256sum | cut -c1-16)
    if [ ! -f "node_modules/.installed-$lockhash" ]; then
      if [ -f package-lock.json ]; then npm ci --no-audit --no-fund --loglevel=error; else npm install --no-audit --no-fund --loglevel=error; fi
      touch "node_modules/.installed-$lockhash"
    fi
    npm run --silent build )
fi
mkdir -p var
.venv/bin/python manage.py collectstatic --noinput -v0
.venv/bin/python manage.py migrate --noinput -v0
