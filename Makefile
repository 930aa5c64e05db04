# Thin entry points; each target calls a script that also works on its own.
.PHONY: run test setup bench lint compose-check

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

compose-check:
	docker-compose -f docker-compose.yml config -q
