# PostgreSQL, a one-shot migration, the API and any number of workers:
#   docker compose up -d --scale worker=4
# Set POSTGRES_PASSWORD in the environment or in .env. Of the settings, only those below are
# passed on from there (README, "Deploy"); API_PORT is the host port of the API.
x-autolabel: &autolabel
  build: .
  image: autolabel
  restart: unless-stopped
  environment: &env
    AUTOLABEL_DATABASE_URL: postgresql+psycopg://autolabel:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/autolabel
    AUTOLABEL_LOG_LEVEL: ${AUTOLABEL_LOG_LEVEL:-INFO}
  depends_on:
    postgres:
      condition: service_healthy
    migrate:
      condition: service_completed_successfully

services:
  postgres:
    image: postgres:16-alpine
    restart: unless-stopped
    environment:
      POSTGRES_USER: autolabel
      POSTGRES_DB: autolabel
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U autolabel -d autolabel"]
      interval: 5s
      timeout: 5s
      retries: 10

  migrate:
    <<: *autolabel
    restart: "no"
    command: ["autolabel", "db", "upgrade"]
    depends_on:
      postgres:
        condition: service_healthy

  api:
    <<: *autolabel
    command: ["autolabel", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      <<: *env
      AUTOLABEL_MAX_UPLOAD_BYTES: ${AUTOLABEL_MAX_UPLOAD_BYTES:-536870912}
    ports:
      - "${API_PORT:-8000}:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 20s

  worker:
    <<: *autolabel
    command: ["autolabel", "worker"]
    environment:
      <<: *env
      AUTOLABEL_WORKER_CONCURRENCY: ${AUTOLABEL_WORKER_CONCURRENCY:-2}
      AUTOLABEL_LEASE_SECONDS: ${AUTOLABEL_LEASE_SECONDS:-60}
    stop_grace_period: 45s

volumes:
  pgdata:
