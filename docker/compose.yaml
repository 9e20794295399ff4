# The service as N replicas behind one published port, with nginx in front.
#
#   docker compose -f docker/compose.yaml up --build -d      # 2 replicas on 127.0.0.1:8000
#   TRIFOCAL_REPLICAS=4 docker compose -f docker/compose.yaml up -d
#   TRIFOCAL_PUBLISH=0.0.0.0:8080 ...                         # listen elsewhere
#
# Only the load balancer publishes a port; the replicas are reached through Docker's DNS, which
# answers the service name `api` with every replica's address (nginx re-resolves it every 10 s,
# so scaling up or down needs no restart of nginx). Every container has a read-only root
# filesystem, a tmpfs /tmp, no capabilities, and runs as a non-root user.
name: trifocal

x-hardening: &hardening
  read_only: true
  tmpfs:
    - /tmp:size=64m,mode=1777
  cap_drop: [ALL]
  security_opt:
    - no-new-privileges:true
  init: true
  restart: unless-stopped

services:
  api:
    <<: *hardening
    image: ${TRIFOCAL_IMAGE:-trifocal:latest}
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim-bookworm}
    user: "10001:10001"
    environment:
      TRIFOCAL_HOST: 0.0.0.0
      TRIFOCAL_PORT: "8000"
      TRIFOCAL_WORKERS: ${TRIFOCAL_WORKERS:-1}
      TRIFOCAL_LOG_LEVEL: ${TRIFOCAL_LOG_LEVEL:-info}
      TRIFOCAL_MAX_BODY_BYTES: ${TRIFOCAL_MAX_BODY_BYTES:-67108864}
      TRIFOCAL_MAX_BATCH_ITEMS: ${TRIFOCAL_MAX_BATCH_ITEMS:-100000}
      TRIFOCAL_REQUEST_TIMEOUT_S: ${TRIFOCAL_REQUEST_TIMEOUT_S:-30}
      TRIFOCAL_CORS_ORIGINS: ${TRIFOCAL_CORS_ORIGINS:-}
      TRIFOCAL_API_KEY: ${TRIFOCAL_API_KEY:-}
    expose:
      - "8000"
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"
      interval: 10s
      timeout: 5s
      start_period: 20s
      retries: 3
    # Longer than the compute deadline, so that SIGTERM lets in-flight requests finish.
    stop_grace_period: 40s
    deploy:
      replicas: ${TRIFOCAL_REPLICAS:-2}

  lb:
    <<: *hardening
    image: ${TRIFOCAL_LB_IMAGE:-nginxinc/nginx-unprivileged:1.28-alpine}
    user: "101:101"
    # Our nginx.conf replaces the image's whole configuration; bypass its entrypoint scripts,
    # which would try to edit files under /etc/nginx.
    entrypoint: ["nginx", "-g", "daemon off;"]
    volumes:
      - ./nginx.conf:/etc/nginx/nginx.conf:ro
    ports:
      - "${TRIFOCAL_PUBLISH:-127.0.0.1:8000}:8080"
    depends_on:
      api:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8080/lb-healthz"]
      interval: 10s
      timeout: 5s
      retries: 3
