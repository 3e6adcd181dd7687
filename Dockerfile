# wenosph: one image for the API and the workers (see docker-compose.yml).
#   docker build -t wenosph .
#   docker run --rm -p 127.0.0.1:8000:8000 -v wenosph-data:/data wenosph   # API + one worker
FROM python:3.11-slim

# NUMBA_CACHE_DIR: Numba writes its compiled kernels there (the installed package is read-only
# for the service's user). WENOSPH_HOST: inside the container the API listens on every
# interface; publish the port on 127.0.0.1 only (as docker-compose.yml does).
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/home/wenosph/.cache/numba \
    MPLCONFIGDIR=/home/wenosph/.cache/matplotlib \
    WENOSPH_DATA_DIR=/data \
    WENOSPH_HOST=0.0.0.0 \
    WENOSPH_PORT=8000

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin wenosph \
    && mkdir -p /data /home/wenosph/.cache/numba /home/wenosph/.cache/matplotlib \
    && chown -R wenosph:wenosph /data /home/wenosph/.cache

WORKDIR /opt/wenosph
COPY pyproject.toml README.md ./
COPY engine ./engine
COPY service ./service
COPY cases ./cases
RUN pip install . && rm -rf build *.egg-info

USER wenosph
# compile the Numba kernels once at build time, into NUMBA_CACHE_DIR (a first job then starts
# at once instead of compiling for about a minute)
RUN python -c "import engine; \
engine.run(engine.load_case({'problem': 'reconstruction', 'n': 16})); \
engine.run(engine.load_case({'problem': 'reconstruction', 'n': 16, 'fit': 'mls'})); \
engine.run(engine.load_case({'problem': 'vortex', 'resolution': 8, 'outputs': [0.05]}))"

VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s \
    CMD python -c "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/health' % os.environ.get('WENOSPH_PORT', '8000'), timeout=4)"
# API plus WENOSPH_WORKERS (default 1) worker processes; SIGTERM stops both cleanly
CMD ["wenosph", "serve"]
