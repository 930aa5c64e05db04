# One Dockerfile, one image per role (docker-compose.yml picks the target):
#   web    - the Django site (gunicorn, static files by whitenoise) and the web-queue worker: `.[web]`, no torch,
#            spaCy or pyrender, so a web node starts small and fast;
#   worker - the model worker (`.[worker]`): torch, spaCy, pyrender with EGL; it never imports Django.
# Both install from the one lock (requirements.lock) as constraints.

FROM node:20-bookworm-slim AS frontend
WORKDIR /src/frontend
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund --loglevel=error
COPY frontend/ ./
RUN npm run build  # writes /src/backend/static/frontend

FROM python:3.11-slim-bookworm AS base
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app
RUN useradd --create-home --uid 1000 motioneval && mkdir -p /data && chown motioneval /data
COPY pyproject.toml requirements.lock manage.py ./
COPY backend backend
COPY worker worker

FROM base AS web
RUN pip install -c requirements.lock -e ".[web]"
COPY --from=frontend /src/backend/static/frontend backend/static/frontend
ENV DJANGO_SETTINGS_MODULE=backend.settings_production STATIC_ROOT=/app/static MOTIONEVAL_VAR=/data/var
RUN SECRET_KEY=collectstatic-only ALLOWED_HOSTS=build python manage.py collectstatic --noinput -v0
USER motioneval
EXPOSE 8000

FROM base AS worker
RUN apt-get update && apt-get install -y --no-install-recommends libegl1 libgl1 libxrender1 ffmpeg \
    && rm -rf /var/lib/apt/lists/*
# The lock pins the CPU build of torch (torch==2.13.0+cpu), published on PyTorch's own index.
RUN pip install --extra-index-url https://download.pytorch.org/whl/cpu -c requirements.lock -e ".[worker]"
ENV PYOPENGL_PLATFORM=egl MOTIONEVAL_CHECKPOINTS=/data/checkpoints
USER motioneval
