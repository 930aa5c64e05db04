# Scale-out layout: web, a web-queue worker, model workers (scale with --scale worker=N), Redis, PostgreSQL.
x-env: &env
  DATABASE_URL: postgres://motioneval:motioneval@postgres:5432/motioneval
  REDIS_URL: redis://redis:6379/0
  SECRET_KEY: ${SECRET_KEY:-change-me}
  ALLOWED_HOSTS: ${ALLOWED_HOSTS:-localhost,127.0.0.1}
  MEDIA_ROOT: /data/media
  MOTIONEVAL_CHECKPOINTS: /data/checkpoints

services:
  web:
    build: .
    command: sh -c "python manage.py migrate --noinput && gunicorn backend.wsgi --bind 0.0.0.0:8000 --workers 3 --threads 4"
    environment: *env
    ports: ["8000:8000"]
    volumes: [data:/data]
    depends_on:
      postgres: {condition: service_healthy}
      redis: {condition: service_started}
  webworker:
    build: .
    command: celery -A backend.celery worker -Q web -c 2 --loglevel=INFO
    environment: *env
    volumes: [data:/data]
    depends_on: [postgres, redis]
  worker:
    build: .
    command: celery -A worker.celery_app worker -Q models -c 1 --loglevel=INFO
    environment: *env
    volumes: [data:/data]
    depends_on: [redis]
  redis:
    image: redis:7-alpine
    command: redis-server --save "" --appendonly no
  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: motioneval
      POSTGRES_PASSWORD: motioneval
      POSTGRES_DB: motioneval
    volumes: [pgdata:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U motioneval"]
      interval: 5s
      retries: 10

volumes:
  data:
  pgdata:
