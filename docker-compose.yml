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
      # the names the API answers to (the Host header); set the lab's name, or WENOSPH_BASE_URL
      WENOSPH_ALLOWED_HOSTS: ${WENOSPH_ALLOWED_HOSTS:-127.0.0.1,localhost,::1}
      WENOSPH_BASE_URL: ${WENOSPH_BASE_URL:-}
    ports:
      - "127.0.0.1:${WENOSPH_PUBLISH_PORT:-8000}:8000"
    volumes:
      - wenosph-data:/data
    # /health is 200 only when the database passes its check, a worker has reported within
    # the lease and the data directory is writable ("degraded", 503, otherwise: urlopen fails)
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4)"]
      interval: 5s
      timeout: 5s
      retries: 5
      start_period: 60s
    stop_grace_period: 30s            # `serve` stops after uvicorn shuts down
    restart: unless-stopped

  worker:
    image: wenosph:latest
    command: ["wenosph", "worker"]
    init: true
    depends_on:
      api:
        # started, not healthy: the API is healthy only once a worker reports (the worker and
        # the API may create the database at once: the store takes care of that race)
        condition: service_started
    environment:
      <<: *service-env
      WENOSPH_EXECUTOR: ${WENOSPH_EXECUTOR:-local}
      WENOSPH_DASK_SCHEDULER: ${WENOSPH_DASK_SCHEDULER:-}
      # Numba threads per worker container (0: every core the container sees); with
      # --scale worker=N set it to cores / N, or the workers oversubscribe the cores
      WENOSPH_NUMBA_THREADS: ${WENOSPH_NUMBA_THREADS:-0}
    volumes:
      - wenosph-data:/data
    # healthy while this container's worker renews its heartbeat in the job database (the same
    # heartbeat the API's /health counts); a worker process that dies ends the container, and
    # the restart policy brings it back
    healthcheck:
      test: ["CMD", "python", "-m", "service.worker", "--check"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 60s
    stop_grace_period: 30s            # SIGTERM: the running job goes back to the queue
    restart: unless-stopped

volumes:
  wenosph-data:
