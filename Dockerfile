# One image for web and worker; the compose file picks the command.
FROM python:3.11-slim-bookworm
RUN apt-get update && apt-get install -y --no-install-recommends libegl1 libgl1 libxrender1 nodejs npm \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY . .
RUN python -m venv .venv && .venv/bin/pip install --no-cache-dir -c requirements.lock -e . \
    && (cd frontend && npm ci && npm run build) && .venv/bin/python manage.py collectstatic --noinput
ENV PATH=/app/.venv/bin:$PATH PYOPENGL_PLATFORM=egl
