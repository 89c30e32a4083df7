# Production on one host: PostgreSQL, Redis, an S3-compatible store (MinIO), the API, workers,
# the watchdog schedule (beat) and nginx. Start: docker compose up -d --build
# More workers: GRIP_TENANT_MAX_IN_FLIGHT=4 docker compose up -d --scale worker=4 (the quota
# follows the worker count; preview videos: --scale render-worker=N)
# A first API key: docker compose run --rm api grip admin create-key --email you@clinic
name: grip

x-grip: &grip
  build:
    context: .
    dockerfile: infra/Dockerfile
  image: grip-platform
  restart: unless-stopped
  environment: &grip-env
    GRIP_DATABASE_URL: postgresql://grip:${POSTGRES_PASSWORD:-grip}@postgres:5432/grip
    GRIP_BROKER_URL: redis://redis:6379/0
    GRIP_BLOB_URL: s3://grip-blobs
    GRIP_S3_ENDPOINT_URL: http://minio:9000
    AWS_ACCESS_KEY_ID: ${MINIO_ROOT_USER:-grip}
    AWS_SECRET_ACCESS_KEY: ${MINIO_ROOT_PASSWORD:-grip-secret}
    AWS_DEFAULT_REGION: us-east-1
    # a clinic's runs in the broker or running at once (the rest wait their turn in the
    # outbox): the number of worker processes, so another clinic waits at most one run
    GRIP_TENANT_MAX_IN_FLIGHT: ${GRIP_TENANT_MAX_IN_FLIGHT:-1}
  volumes:
    - grip-var:/var/lib/grip

services:
  postgres:
    image: postgres:16
    restart: unless-stopped
    environment:
      POSTGRES_USER: grip
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-grip}
      POSTGRES_DB: grip
    volumes:
      - postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U grip -d grip"]
      interval: 5s
      timeout: 3s
      retries: 20

  redis:
    image: redis:7
    restart: unless-stopped
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redis:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20

  minio:
    image: minio/minio
    restart: unless-stopped
    command: ["server", "/data", "--console-address", ":9001"]
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:-grip}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:-grip-secret}
    volumes:
      - minio:/data
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 5s
      retries: 20

  minio-setup:  # creates the bucket once
    image: minio/mc
    depends_on:
      minio:
        condition: service_healthy
    entrypoint: ["/bin/sh", "-c"]
    command:
      - mc alias set grip http://minio:9000 "$$MINIO_ROOT_USER" "$$MINIO_ROOT_PASSWORD"
        && mc mb --ignore-existing grip/grip-blobs
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:-grip}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:-grip-secret}
    healthcheck:
      test: ["CMD", "mc", "--version"]
    restart: "no"

  migrate:
    <<: *grip
    command: ["grip", "db", "upgrade"]
    restart: "no"
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import services.store.migrate"]

  api:
    <<: *grip
    command: ["grip", "serve", "--host", "0.0.0.0", "--port", "8000"]
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
      minio-setup:
        condition: service_completed_successfully
    expose: ["8000"]
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 10

  worker:  # scale with --scale worker=N; one run at a time per worker process
    <<: *grip
    command: ["grip", "worker", "--concurrency", "1", "--no-beat",
              "--queues", "runs,maintenance"]
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
      minio-setup:
        condition: service_completed_successfully
    healthcheck:
      test: ["CMD-SHELL",
             "celery -A workers.celery_app:app inspect ping --timeout 5 | grep -q \"@$$HOSTNAME\""]
      interval: 30s
      timeout: 15s
      retries: 5
      start_period: 60s

  render-worker:  # the render stage (preview videos, offscreen on the CPU), its own queue
    <<: *grip
    command: ["grip", "worker", "--concurrency", "1", "--no-beat", "--queues", "render"]
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
      minio-setup:
        condition: service_completed_successfully
    healthcheck:
      test: ["CMD-SHELL",
             "celery -A workers.celery_app:app inspect ping --timeout 5 | grep -q \"@$$HOSTNAME\""]
      interval: 30s
      timeout: 15s
      retries: 5
      start_period: 60s

  beat:  # the watchdog schedule: exactly one per deployment
    <<: *grip
    command: ["celery", "-A", "workers.celery_app:app", "beat", "--loglevel", "info",
              "--schedule", "/var/lib/grip/celerybeat-schedule"]
    depends_on:
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c",
             "import pathlib, sys; sys.exit(not any(b'beat' in p.read_bytes() for p in pathlib.Path('/proc').glob('[0-9]*/cmdline')))"]
      interval: 30s
      timeout: 5s
      retries: 3

  web:
    image: nginx:1.27-alpine
    restart: unless-stopped
    depends_on:
      api:
        condition: service_healthy
    ports:
      - "${GRIP_WEB_PORT:-8080}:80"
    volumes:
      - ./infra/nginx.conf:/etc/nginx/conf.d/default.conf:ro
      - ./web/dist:/usr/share/nginx/html:ro
    healthcheck:
      test: ["CMD", "wget", "-qO-", "http://127.0.0.1/healthz"]
      interval: 10s
      timeout: 3s
      retries: 10

volumes:
  grip-var:
  postgres:
  redis:
  minio:
