#!/usr/bin/env bash
# The whole test suite with all of its own set-up: Debian packages and services (scripts/system.sh), the
# Python and npm dependencies (scripts/setup.sh), then lint, the import contracts, the frontend unit tests,
# every Python layer on SQLite, and the database-facing tests again on PostgreSQL. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/system.sh
scripts/setup.sh
mkdir -p artifacts
.venv/bin/ruff check backend worker tests bench
PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" .venv/bin/lint-imports  # the boundaries: pyproject.toml [tool.importlinter]
if [ -f frontend/package.json ]; then (cd frontend && npm test --silent); fi
.venv/bin/python -m pytest "$@"
PG_URL=${TEST_POSTGRES_URL:-postgres://postgres@127.0.0.1:5432/motioneval}
if .venv/bin/python -c "import psycopg,sys; psycopg.connect('$PG_URL'.rsplit('/',1)[0]+'/postgres', connect_timeout=2).close()" 2>/dev/null; then
  echo "== database tests again on PostgreSQL ($PG_URL)"
  DATABASE_URL=$PG_URL .venv/bin/python -m pytest -m "postgres" -p no:cacheprovider "$@"
else
  echo "PostgreSQL not reachable at $PG_URL: skipped the PostgreSQL pass" >&2
  [ -n "${CI:-}" ] && exit 1
fi
