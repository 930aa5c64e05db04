# MotionEval in production (docs/deploying.md): web (gunicorn + whitenoise), the web-queue worker, model
# workers per work class (interactive, batch, render; scale each with --scale batch=N), Redis with an append-only file, PostgreSQL with a volume.
# Required in the environment or an .env file next to this file: SECRET_KEY, ALLOWED_HOSTS (the public host
# names) and POSTGRES_PASSWORD. Put a TLS proxy in front of port 8000 (it must set X-Forwarded-Proto).
x-env: &env
  DJANGO_SETTINGS_MODULE: backend.settings_production
  DATABASE_URL: postgres://motioneval:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD (docs/deploying.md)}@postgres:5432/motioneval
  REDIS_URL: redis://redis:6379/0
  SECRET_KEY: ${SECRET_KEY:?set SECRET_KEY to a long random string (docs/deploying.md)}
  # 127.0.0.1: the container's own health check.
  ALLOWED_HOSTS: ${ALLOWED_HOSTS:?set ALLOWED_HOSTS to the public host names (docs/deploying.md)},127.0.0.1
  MOTIONEVAL_HTTPS: ${MOTIONEVAL_HTTPS:-1}
  MEDIA_ROOT: /data/media
  MOTIONEVAL_VAR: /data/var
  MOTIONEVAL_CHECKPOINTS: /data/checkpoints
  # Two installations on one Redis: give each its own name (it prefixes every Redis key and exchange).
  MOTIONEVAL_INSTALLATION: ${MOTIONEVAL_INSTALLATION:-motioneval}

x-model-worker: &model-worker
  build: {context: ., target: worker}
  image: motioneval-worker:${MOTIONEVAL_VERSION:-latest}
  environment: *env
  volumes: [media:/data]
  restart: unless-stopped
  depends_on:
    redis: {condition: service_healthy}

x-model-health: &model-health
  interval: 30s
  timeout: 15s
  retries: 3
  start_period: 120s

x-web-image: &web-image
  build: {context: ., target: web}
  image: motioneval-web:${MOTIONEVAL_VERSION:-latest}

services:
  web:
    <<: *web-image
    # Migrations run on every start, before gunicorn takes requests (they are no-ops when up to date).
    command: >-
      sh -c 'python manage.py migrate --noinput &&
      exec gunicorn backend.wsgi --bind 0.0.0.0:8000 --workers "$${WEB_WORKERS:-3}" --threads 4
      --timeout 60 --graceful-timeout 30 --access-logfile -'
    environment: *env
    ports: ["${WEB_PORT:-8000}:8000"]
    volumes: [media:/data]
    restart: unless-stopped
    depends_on:
      postgres: {condition: service_healthy}
      redis: {condition: service_healthy}
    healthcheck:
      # /health.json answers 503 when the database or Redis does not.
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health.json', timeout=8)"]
      interval: 15s
      timeout: 10s
      retries: 5
      start_period: 60s
  webworker:
    <<: *web-image
    command: sh -c 'exec celery -A backend.celery worker -Q web -c 2 -n "web-$$MOTIONEVAL_INSTALLATION@%h" --loglevel=INFO'
    environment: *env
    volumes: [media:/data]
    restart: unless-stopped
    depends_on:
      web: {condition: service_healthy}  # the schema is migrated
    healthcheck:
      test: ["CMD-SHELL", "celery -A backend.celery inspect ping -t 5 -d \"web-$$MOTIONEVAL_INSTALLATION@$$HOSTNAME\""]
      interval: 30s
      timeout: 15s
      retries: 3
      start_period: 30s
  # Model workers, one service per work class so each scales on its own (docs/deploying.md):
  #   docker-compose up -d --scale batch=4   (each container is its own host name)
  interactive:  # the visitor demo: kept free of batch and render work, so a visitor never waits behind them
    <<: *model-worker
    command: sh -c 'exec celery -A worker.celery_app worker -Q interactive -c 1 -n "interactive-$$MOTIONEVAL_INSTALLATION@%h" --loglevel=INFO'
    healthcheck:
      <<: *model-health
      test: ["CMD-SHELL", "celery -A worker.celery_app inspect ping -t 5 -d \"interactive-$$MOTIONEVAL_INSTALLATION@$$HOSTNAME\""]
  batch:  # a study's generation
    <<: *model-worker
    command: sh -c 'exec celery -A worker.celery_app worker -Q batch -c 1 -n "batch-$$MOTIONEVAL_INSTALLATION@%h" --loglevel=INFO'
    healthcheck:
      <<: *model-health
      test: ["CMD-SHELL", "celery -A worker.celery_app inspect ping -t 5 -d \"batch-$$MOTIONEVAL_INSTALLATION@$$HOSTNAME\""]
  render:  # pyrender previews (MP4, GIF, poster)
    <<: *model-worker
    command: sh -c 'exec celery -A worker.celery_app worker -Q render -c 1 -n "render-$$MOTIONEVAL_INSTALLATION@%h" --loglevel=INFO'
    healthcheck:
      <<: *model-health
      test: ["CMD-SHELL", "celery -A worker.celery_app inspect ping -t 5 -d \"render-$$MOTIONEVAL_INSTALLATION@$$HOSTNAME\""]
  redis:
    image: redis:7-alpine
    # Append-only file, fsync every second: queued jobs and results survive a restart.
    command: redis-server --appendonly yes --appendfsync everysec --save 300 1
    volumes: [redisdata:/data]
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: motioneval
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD (docs/deploying.md)}
      POSTGRES_DB: motioneval
    volumes: [pgdata:/var/lib/postgresql/data]
    restart: unless-stopped
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U motioneval -d motioneval"]
      interval: 5s
      timeout: 3s
      retries: 10

volumes:
  media:      # /data: media (clips, previews, exports), checkpoints, var (import staging)
  pgdata:     # the database
  redisdata:  # Redis's append-only file
