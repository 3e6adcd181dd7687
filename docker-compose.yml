# A lab deployment: the API and the workers as separate services on one image, sharing the job
# database and results on a named volume.
#   docker compose up -d --build
#   docker compose up -d --scale worker=2        # more workers (they share the SQLite queue)
#   WENOSPH_TOKEN=... docker compose up -d        # require a bearer token on every route
# The API is published on 127.0.0.1:8000 only; put a reverse proxy in front to expose it.
# SQLite needs the volume on a local file system (a named volume is; NFS is not).
# PIP_NO_INDEX=1: build from docker/wheels (docker/fetch-wheels.sh) without PyPI.
x-service-env: &service-env
  WENOSPH_LEASE_SECONDS: ${WENOSPH_LEASE_SECONDS:-60}
  WENOSPH_HEARTBEAT_SECONDS: ${WENOSPH_HEARTBEAT_SECONDS:-5}

services:
  api:
    build:
      context: .
      args:
        PIP_NO_INDEX: ${PIP_NO_INDEX:-0}
    image: wenosph:latest
    command: ["wenosph", "serve"]
    init: true                        # a minimal init as PID 1 reaps and forwards signals
    environment:
      <<: *service-env
      WENOSPH_WORKERS: "0"            # jobs run in the worker service, not in the API container
      WENOSPH_TOKEN: ${WENOSPH_TOKEN:-}
      WENOSPH_MAX_PARTICLES: ${WENOSPH_MAX_PARTICLES:-1000000}
      WENOSPH_MAX_STEPS: ${WENOSPH_MAX_STEPS:-1000000}
      WENOSPH_MAX_QUEUED: ${WENOSPH_MAX_QUEUED:-100}
    ports:
      - "127.0.0.1:${WENOSPH_PUBLISH_PORT:-8000}:8000"
    volumes:
      - wenosph-data:/data
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4)"]
      interval: 5s
      timeout: 5s
      retries: 5
      start_period: 10s
    stop_grace_period: 30s            # `serve` stops after uvicorn shuts down
    restart: unless-stopped

  worker:
    image: wenosph:latest
    command: ["wenosph", "worker"]
    init: true
    depends_on:
      api:
        condition: service_healthy   # the API creates the database before workers start
    environment:
      <<: *service-env
      WENOSPH_EXECUTOR: ${WENOSPH_EXECUTOR:-local}
      WENOSPH_DASK_SCHEDULER: ${WENOSPH_DASK_SCHEDULER:-}
      # Numba threads per worker container (0: every core the container sees); with
      # --scale worker=N set it to cores / N, or the workers oversubscribe the cores
      WENOSPH_NUMBA_THREADS: ${WENOSPH_NUMBA_THREADS:-0}
    volumes:
      - wenosph-data:/data
    # no health check: the image has none and a worker serves no HTTP (its liveness shows in
    # the API's /health, "workers")
    stop_grace_period: 30s            # SIGTERM: the running job goes back to the queue
    restart: unless-stopped

volumes:
  wenosph-data:
