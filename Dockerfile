# wenosph: one image for the API and the workers (see docker-compose.yml).
#   docker build -t wenosph .
#   docker run --rm -p 127.0.0.1:8000:8000 -v wenosph-data:/data wenosph   # API + one worker
#
# The base is pinned to Debian 12 (bookworm) and CPython 3.11; every Python package to the
# version of docker/constraints.txt. Where the registry cannot be reached, build a stand-in
# base of the same Debian release and Python from Debian's packages first
# (docker/build-base-image.sh); where the build cannot reach PyPI, fill a local wheelhouse
# (docker/fetch-wheels.sh) and build with --build-arg PIP_NO_INDEX=1.
ARG BASE_IMAGE=python:3.11-slim-bookworm

# ---- build: the wheel of this project and every dependency, into a virtual environment ----
FROM ${BASE_IMAGE} AS build
ARG PIP_NO_INDEX=0
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_FIND_LINKS=/tmp/wheels \
    PIP_CONSTRAINT=/tmp/wheels/constraints.txt
COPY docker/constraints.txt docker/wheels/ /tmp/wheels/
RUN python -m venv /opt/wenosph \
    && /opt/wenosph/bin/pip install --quiet pip setuptools wheel
WORKDIR /src
COPY pyproject.toml README.md ./
COPY engine ./engine
COPY service ./service
COPY wenosph ./wenosph
RUN /opt/wenosph/bin/pip wheel --quiet --no-deps --no-build-isolation -w /tmp/dist . \
    && /opt/wenosph/bin/pip install --quiet /tmp/dist/wenosph-*.whl \
    && /opt/wenosph/bin/pip uninstall --quiet -y setuptools wheel \
    && /opt/wenosph/bin/python -c "import engine, service.app, wenosph.cli"

# ---- the image: the environment only (no source tree: every process imports the package) ----
FROM ${BASE_IMAGE}
# NUMBA_CACHE_DIR: Numba writes its compiled kernels there (the installed package is read-only
# for the service's user). WENOSPH_HOST: inside the container the API listens on every
# interface; publish the port on 127.0.0.1 only (as docker-compose.yml does).
ENV PATH=/opt/wenosph/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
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
COPY --from=build /opt/wenosph /opt/wenosph

USER wenosph
WORKDIR /home/wenosph
# Compile the Numba kernels once at build time into NUMBA_CACHE_DIR, from the installed package
# (Numba keys its cache by the source file's path: the workers import exactly these files, so
# their first job loads the kernels instead of compiling them for about a minute). Every problem
# and both scheme families. The choices inside a kernel are integer codes, compiled once; the
# path (the fast or the generic fit, the vectorised or the scalar pair pass, the central fit of
# the adaptive WENO) is chosen in Python and has kernels of its own, so each path runs once here.
RUN python -c "import engine; \
[engine.run(engine.load_case(c)) for c in ( \
 {'problem': 'reconstruction', 'n': 16}, \
 {'problem': 'reconstruction', 'n': 16, 'fit': 'mls'}, \
 {'problem': 'vortex', 'resolution': 8, 'outputs': [0.05]}, \
 {'problem': 'vortex', 'resolution': 8, 'fit': 'mls', 'outputs': [0.05]}, \
 {'problem': 'vortex', 'resolution': 8, 'scheme': 'sph', 'outputs': [0.05]}, \
 {'problem': 'vortex', 'resolution': 8, 'reconstruction': 'constant', 'outputs': [0.05]}, \
 {'problem': 'vortex', 'resolution': 8, 'reconstruction': 'muscl', 'divergence': 'renormalised', 'outputs': [0.05]}, \
 {'problem': 'vortex', 'resolution': 8, 'weno_stencils': 'adaptive', 'outputs': [0.05]}, \
 {'problem': 'vortex', 'resolution': 8, 'weno_stencils': 'adaptive', 'fit': 'mls', 'outputs': [0.05]}, \
 {'problem': 'vortex', 'resolution': 8, 'divergence': 'corrected1', 'outputs': [0.05]}, \
 {'problem': 'acoustic_pulse', 'resolution': 16, 'outputs': [0.1]}, \
 {'problem': 'blast_wave', 'resolution': 16, 'outputs': [0.1]})]" \
    && python -c "import engine, pathlib; print('numba cache:', len(list(pathlib.Path('/home/wenosph/.cache/numba').rglob('*.nbi'))), 'kernels for', pathlib.Path(engine.__file__).parent)"

VOLUME ["/data"]
EXPOSE 8000
# No HEALTHCHECK here: the image also runs workers, which serve no HTTP (docker-compose.yml
# gives the api service its health check).
# API plus WENOSPH_WORKERS (default 1) worker processes; SIGTERM stops both cleanly
CMD ["wenosph", "serve"]
