# Thin entry points; each target calls a script that also works on its own.
.PHONY: run test setup bench lint compose-check load

run:        ## serve the platform on http://127.0.0.1:8000 (SQLite, local Redis, workers, demo model)
	scripts/run.sh

test:       ## every test layer: vitest, pytest on SQLite, database tests on PostgreSQL
	scripts/test.sh

setup:      ## venv, pinned dependencies, frontend build, static files, migrations
	scripts/setup.sh

bench:      ## benchmark scripts; each prints ratios against a baseline measured in the same run
	for b in bench/*.py; do .venv/bin/python $$b || exit 1; done

lint:
	.venv/bin/ruff check backend worker tests bench

compose-check:  ## validate docker-compose.yml (placeholders stand in for the required secrets not set in the shell)
	SECRET_KEY=$${SECRET_KEY:-placeholder} ALLOWED_HOSTS=$${ALLOWED_HOSTS:-example.org} \
	POSTGRES_PASSWORD=$${POSTGRES_PASSWORD:-placeholder} docker-compose -f docker-compose.yml config -q

load:       ## 200 simulated raters against gunicorn + PostgreSQL + Redis on loopback (docs/load.md)
	.venv/bin/python bench/load.py
