# bftq behind one published port.
#
#   docker compose -f docker/compose.yaml up --build -d
#   curl -s localhost:8080/health
#   docker compose -f docker/compose.yaml down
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
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true
