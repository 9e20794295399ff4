# syntax=docker/dockerfile:1
#
# Image of the trifocal service. Build from the repository root:
#
#   docker build -f docker/Dockerfile -t trifocal .
#
# Behind a TLS-intercepting proxy, hand pip that proxy's CA bundle as a build secret (it is
# mounted only for the pip step and never stored in a layer); without it pip uses the system's:
#
#   docker build --secret id=pip_ca,src=/etc/ssl/certs/ca-certificates.crt ...
#   buildah bud --format docker --secret id=pip_ca,src=/etc/ssl/certs/ca-certificates.crt ...
#
# BASE_IMAGE is the public Python image by default; on a machine that reaches no image
# registry, scripts/build_base_image makes a Debian bookworm stand-in and the build is given
# --build-arg BASE_IMAGE=localhost/trifocal-base:bookworm (see tests/docker/test_container.py).
# Nothing below depends on where Python lives in the base: only on `python3 -m venv`.
ARG BASE_IMAGE=python:3.11-slim-bookworm

# --- builder: a virtual environment holding exactly requirements.lock ----------------------
FROM ${BASE_IMAGE} AS builder

ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_NO_INPUT=1 \
    PIP_ROOT_USER_ACTION=ignore

RUN python3 -m venv /opt/venv

COPY requirements.lock /tmp/requirements.lock

# Hash-checked, no resolution (the lock is complete), wheels only (no compiler in the image).
# --isolated: only PyPI, no pip configuration or PIP_* variable of the build machine leaks in.
RUN --mount=type=secret,id=pip_ca \
    set -- \
    && if [ -s /run/secrets/pip_ca ]; then set -- --cert /run/secrets/pip_ca; fi \
    && /opt/venv/bin/python -m pip install "$@" \
        --isolated --index-url https://pypi.org/simple \
        --require-hashes --no-deps --only-binary=:all: \
        -r /tmp/requirements.lock \
    && /opt/venv/bin/python -m pip uninstall --isolated -y -q pip setuptools \
    && rm -f /tmp/requirements.lock

# --- runtime: the venv and the service's code, run as an unprivileged user ----------------
FROM ${BASE_IMAGE}

LABEL org.opencontainers.image.title="trifocal-service" \
      org.opencontainers.image.description="HTTP service for the geometry of one, two and three cameras"

# A fixed, non-root identity without a home or a login shell.
RUN groupadd --gid 10001 trifocal \
    && useradd --uid 10001 --gid trifocal --no-create-home \
        --home-dir /nonexistent --shell /usr/sbin/nologin trifocal

COPY --from=builder /opt/venv /opt/venv

WORKDIR /srv/trifocal
COPY app/ ./app/
COPY api_schemas/ ./api_schemas/
# Bytecode is written now, at build time: at run time the root filesystem is read-only.
RUN /opt/venv/bin/python -m compileall -q /srv/trifocal/app /srv/trifocal/api_schemas

ENV PATH=/opt/venv/bin:$PATH \
    PYTHONPATH=/srv/trifocal \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    TRIFOCAL_HOST=0.0.0.0 \
    TRIFOCAL_PORT=8000

USER 10001:10001
EXPOSE 8000

# No curl in the image: the standard library asks /healthz on the port the service listens on.
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('TRIFOCAL_PORT', '8000') + '/healthz', timeout=4)"]

ENTRYPOINT ["python", "-m", "app"]
