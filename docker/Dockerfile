# SigmaQ service image.
#
# The supported way to build it, with no image registry and no network inside the build, is
# `make image` (docker/build.sh): it debootstraps a Debian base image, fills the wheelhouse
# docker/wheelhouse/ on the host and builds this file on that base. By hand, from the repository
# root (the context must contain pyproject.toml, README.md, core/, service/ and
# docker/wheelhouse/; the root .dockerignore keeps everything else out):
#
#     docker build -f docker/Dockerfile --build-arg BASE_IMAGE=sigmaq-base:local -t sigmaq .
#
# BASE_IMAGE is any image with python3 (>= 3.11) and its venv module; the default is the
# official slim Python image, for hosts that reach a registry. When docker/wheelhouse/ holds
# wheels the package and its dependencies come from there only (pip --no-index); when it holds
# none they come from the package index.
#
# Run. API keys are REQUIRED: with no key configured the service refuses to bind anywhere but
# loopback, and this image binds 0.0.0.0 (see CMD). Keys come from the environment only:
#
#     docker run -p 127.0.0.1:8000:8000 -e SIGMAQ_API_KEYS=change-me -v sigmaq-data:/data sigmaq
#
# Every other setting is a SIGMAQ_ environment variable too (service/settings.py); the CMD
# flags below override the matching variables. The same image runs a Dask scheduler or worker
# with `--entrypoint dask` (docker/compose.cluster.yaml).

ARG BASE_IMAGE=python:3.11-slim-bookworm

# Stage 1 installs into a virtual environment; only that environment reaches the final image,
# so the wheelhouse and the sources add nothing to its size.
FROM ${BASE_IMAGE} AS install

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# First the dependencies, from docker/wheelhouse/deps (when it holds wheels): this layer is
# rebuilt only when a dependency changes, not when SigmaQ's sources do. The running service
# installs nothing and runs no test suite, so the test suites of numpy, scipy, pandas and
# pyarrow (about 100 MB) go; the bytecode is compiled here, on every core (pip compiles on
# one), since the service cannot write it.
COPY docker/wheelhouse/deps /tmp/wheels
RUN python3 -m venv /opt/sigmaq \
    && set -- /tmp/wheels/*.whl \
    && if [ -e "$1" ]; then \
        /opt/sigmaq/bin/pip install --no-cache-dir --no-compile --no-index \
            --find-links /tmp/wheels "$@"; \
    fi \
    && find /opt/sigmaq/lib -depth -type d -name tests \
        -regex '.*/site-packages/\(numpy\|scipy\|pandas\|pyarrow\)/.*' -exec rm -rf {} + \
    && /opt/sigmaq/bin/python -m compileall -q -j 0 /opt/sigmaq/lib > /dev/null

# Then SigmaQ with its `dask` extra, so that the one image runs the API nodes and the Dask
# scheduler and workers of docker/compose.cluster.yaml (they must run the same code): its
# wheel from docker/wheelhouse/sigmaq, or, with no wheelhouse, the sources with every
# dependency from the package index.
WORKDIR /tmp/sigmaq-src
COPY pyproject.toml README.md ./
COPY core ./core
COPY service ./service
COPY docker/wheelhouse/sigmaq /tmp/sigmaq-wheel
RUN set -- /tmp/sigmaq-wheel/sigmaq-*.whl \
    && if [ -e "$1" ]; then \
        /opt/sigmaq/bin/pip install --no-cache-dir --no-index --find-links /tmp/wheels "$1[dask]"; \
    else \
        /opt/sigmaq/bin/pip install --no-cache-dir '.[dask]'; \
    fi \
    && find /opt/sigmaq/lib -depth -type d -name tests \
        -regex '.*/site-packages/\(numpy\|scipy\|pandas\|pyarrow\)/.*' -exec rm -rf {} + \
    && /opt/sigmaq/bin/pip uninstall --yes --quiet pip \
    && /opt/sigmaq/bin/sigmaq --help > /dev/null \
    && /opt/sigmaq/bin/dask worker --help > /dev/null

FROM ${BASE_IMAGE}

# matplotlib (the HTML report's plots) keeps its font cache in /tmp, not in the data volume.
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    LANG=C.UTF-8 \
    MPLCONFIGDIR=/tmp/matplotlib \
    PATH=/opt/sigmaq/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin

# An unprivileged user that owns nothing but the data directory.
RUN groupadd --system --gid 10001 sigmaq \
    && useradd --system --uid 10001 --gid sigmaq --home-dir /data --no-create-home \
        --shell /usr/sbin/nologin sigmaq \
    && mkdir -p /data \
    && chown 10001:10001 /data

COPY --from=install /opt/sigmaq /opt/sigmaq
# Dask reads its configuration from the environment's etc/dask (docker/dask.yaml says why).
COPY docker/dask.yaml /opt/sigmaq/etc/dask/sigmaq.yaml

# Metadata (SQLite, WAL) and artifacts live here; mount a named volume so that a restart or
# an image upgrade keeps every acknowledged dataset, model and policy.
VOLUME ["/data"]
WORKDIR /data

USER 10001:10001
EXPOSE 8000

# /healthz needs no API key. Neither base has curl, so use the interpreter; the port is the
# one CMD binds.
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"]

ENTRYPOINT ["sigmaq"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000", "--data-dir", "/data"]
