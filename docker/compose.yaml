# bftq behind one published port.
#
#   docker compose -f docker/compose.yaml up --build -d
#   curl -s localhost:8080/health
#   docker compose -f docker/compose.yaml down
#
# Replicas (profile `replicas`): Redis, two bftq replicas sharing it and an
# HAProxy in front of them on port 8090 (docker/haproxy.cfg). An episode
# may go to either replica; one replica at a time can be replaced.
#
#   docker compose -f docker/compose.yaml --profile replicas up --build -d
#   curl -s localhost:8090/ready
#
# Every BFTQ_* variable of `bftq serve` can be set under `environment`
# (docker/Dockerfile lists them); the values below are the image's defaults.
name: bftq

services:
  bftq:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: bftq:latest
    ports:
      - "${BFTQ_PORT:-8080}:8080"
    environment:
      BFTQ_MODE: fitted
      BFTQ_EPISODE_TTL: "3600"
      BFTQ_MAX_EPISODES: "100000"
      BFTQ_REQUEST_TIMEOUT: "8"
      # BFTQ_MODEL: /models/my.bftq     (with the volume below)
    # volumes:
    #   - ../models/my.bftq:/models/my.bftq:ro
    # The health check is the image's (`/bftq health`).
    # SIGTERM drains for at most BFTQ_REQUEST_TIMEOUT + 1 s: wait a bit more.
    stop_grace_period: 15s
    restart: unless-stopped
    read_only: true
    # Model uploads are streamed to /tmp before they are checked.
    tmpfs:
      - /tmp
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true

  # --- profile `replicas` ---------------------------------------------------
  redis:
    profiles: [replicas]
    image: redis:7-alpine
    # Episodes are kept while Redis runs; add persistence (--appendonly yes
    # and a volume) for them to survive a restart of Redis itself.
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    restart: unless-stopped

  bftq-1: &replica
    profiles: [replicas]
    image: bftq:latest
    depends_on: [redis]
    environment:
      BFTQ_STORE: redis://redis:6379
      BFTQ_STORE_PREFIX: bftq
      BFTQ_MODE: fitted
      BFTQ_EPISODE_TTL: "3600"
      BFTQ_REQUEST_TIMEOUT: "8"
    stop_grace_period: 15s
    restart: unless-stopped
    read_only: true
    # Model uploads are streamed to /tmp before they are checked.
    tmpfs:
      - /tmp
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true

  bftq-2: *replica

  lb:
    profiles: [replicas]
    image: haproxy:2.8-alpine
    depends_on: [bftq-1, bftq-2]
    volumes:
      - ./haproxy.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro
    ports:
      - "${BFTQ_LB_PORT:-8090}:8080"
    restart: unless-stopped
