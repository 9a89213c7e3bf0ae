# SigmaQ service image.
#
# Build from the repository root (the context must contain pyproject.toml, README.md, core/
# and service/; the root .dockerignore keeps everything else out):
#
#     docker build -f docker/Dockerfile -t sigmaq .
#
# Run. API keys are REQUIRED: with no key configured the service refuses to bind anywhere but
# loopback, and this image binds 0.0.0.0 (see CMD). Keys come from the environment only:
#
#     docker run -p 8000:8000 -e SIGMAQ_API_KEYS=change-me -v sigmaq-data:/data sigmaq
#
# Every other setting is a SIGMAQ_ environment variable too (service/settings.py); the CMD
# flags below override the matching variables.

FROM python:3.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# An unprivileged user that owns nothing but the data directory.
RUN groupadd --system --gid 10001 sigmaq \
    && useradd --system --uid 10001 --gid sigmaq --home-dir /data --no-create-home \
        --shell /usr/sbin/nologin sigmaq \
    && mkdir -p /data \
    && chown 10001:10001 /data

# Install the package with its runtime dependencies only (no [test] extra), then drop the
# sources: the installed copy in site-packages is what runs.
WORKDIR /tmp/sigmaq-src
COPY pyproject.toml README.md ./
COPY core ./core
COPY service ./service
RUN pip install --no-cache-dir . \
    && rm -rf /tmp/sigmaq-src

# Metadata (SQLite, WAL) and artifacts live here; mount a named volume so that a restart or
# an image upgrade keeps every acknowledged dataset, model and policy.
VOLUME ["/data"]
WORKDIR /data

USER 10001:10001
EXPOSE 8000

# /healthz needs no API key. The slim image has no curl, so use the interpreter it has; the
# port is the one CMD binds.
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"]

ENTRYPOINT ["sigmaq"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000", "--data-dir", "/data"]
