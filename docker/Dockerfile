# bftq: the Budgeted Fitted-Q policy server, as a small static image.
#
#   docker build -f docker/Dockerfile -t bftq .      (from the repository root)
#   docker run --rm -p 8080:8080 bftq
#   curl -s localhost:8080/health
#
# Stage 1 builds a static (musl) binary; stage 2 is that binary alone in an
# empty (FROM scratch) image, run as an unprivileged user. The served model
# is embedded in the binary (models/paper-5x5.bftq); to serve another, mount
# it and set BFTQ_MODEL, e.g. -v "$PWD/my.bftq:/models/my.bftq:ro"
# -e BFTQ_MODEL=/models/my.bftq.
#
# Configuration is by environment variable (see `bftq serve --help`):
#   BFTQ_ADDR             listen address; 0.0.0.0:8080 in this image
#   BFTQ_MODEL            model file; unset: the embedded model
#   BFTQ_MODE             fitted | hull (default fitted)
#   BFTQ_EPISODE_TTL      seconds an unused episode is kept (default 3600)
#   BFTQ_MAX_EPISODES     live episodes at most (default 100000)
#   BFTQ_BODY_LIMIT       request body limit in bytes (default 65536)
#   BFTQ_REQUEST_TIMEOUT  seconds per request; 8 in this image, see below
#   BFTQ_CONCURRENCY      requests handled at once (default 1024)
#   BFTQ_WORKERS          worker threads (default: the CPUs the container may use)
#   BFTQ_LOG              log filter, e.g. debug (logs go to stderr)
#
# Stopping: the server is PID 1 and handles SIGTERM itself: it stops
# accepting, lets requests in flight finish for at most BFTQ_REQUEST_TIMEOUT
# + 1 s, and exits 0. BFTQ_REQUEST_TIMEOUT is 8 here so that this fits in the
# 10 s that `docker stop` waits by default before it kills.

# Any official Rust image of Rust >= 1.89 on Debian works (it needs rustup).
ARG RUST_IMAGE=rust:1.95-slim-bookworm

FROM ${RUST_IMAGE} AS build
WORKDIR /src
# The static target of the build machine's own architecture (x86_64 or
# aarch64). Rust's musl targets bring their own C runtime: no C code is built,
# so no musl-tools are needed.
RUN rustup target add "$(uname -m)-unknown-linux-musl"
# What the build reads is listed in .dockerignore (a whitelist).
COPY . .
# The cache mounts keep the crates and the build between `docker build`s;
# the binary is copied out of the cached target directory.
RUN --mount=type=cache,id=bftq-cargo-registry,target=/usr/local/cargo/registry \
    --mount=type=cache,id=bftq-target,target=/src/target \
    target="$(uname -m)-unknown-linux-musl" \
    && cargo build --release --locked --target "$target" --bin bftq \
    && install -D -m 0755 "target/$target/release/bftq" /out/bftq \
    && install -d -m 1777 /out/tmp \
    && /out/bftq --version

FROM scratch AS runtime
LABEL org.opencontainers.image.title="bftq" \
      org.opencontainers.image.description="Budgeted Fitted-Q policy server (HTTP v1 API)" \
      org.opencontainers.image.licenses="MIT"
# One layer: the binary, and /tmp, where a model upload (POST
# /v1/admin/models) is streamed before it is checked (with a read-only
# root, mount a tmpfs there).
COPY --from=build /out/ /
USER 65532:65532
ENV BFTQ_ADDR=0.0.0.0:8080 \
    BFTQ_REQUEST_TIMEOUT=8
EXPOSE 8080
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=5s --start-period=5s --retries=3 CMD ["/bftq", "health"]
ENTRYPOINT ["/bftq"]
CMD ["serve"]
