# syntax=docker/dockerfile:1
# meshmend service image: multi-stage release build, distroless runtime, non-root.
#
#   docker build -t meshmend .
#   docker run -p 8080:8080 -v meshmend-data:/data meshmend
#
# Configuration is by environment (docs/service.md); the defaults below listen on all
# interfaces and keep the SQLite database, uploads and results in the /data volume. Listening
# on all interfaces needs API keys: pass MESHMEND_API_KEYS (name:TOKEN,...) or mount a file
# and set MESHMEND_API_KEYS_FILE; with none the server refuses to start and says why.
# Replicas: MESHMEND_DATABASE_URL=postgres://... and MESHMEND_BLOB_URL=s3://bucket/prefix.

ARG RUST_VERSION=1.95
# Build on Debian 12 (bookworm) because the runtime is distroless cc-debian12: the glibc the
# binary links against must not be newer than the runtime's.
FROM rust:${RUST_VERSION}-bookworm AS chef
RUN cargo install cargo-chef --locked
WORKDIR /app

FROM chef AS planner
COPY . .
RUN cargo chef prepare --recipe-path recipe.json

FROM chef AS builder
COPY --from=planner /app/recipe.json recipe.json
# Dependencies only: this layer is cached until Cargo.toml/Cargo.lock change.
RUN cargo chef cook --release --locked --recipe-path recipe.json
COPY . .
RUN cargo build --release --locked --bin meshmend \
 && strip target/release/meshmend \
 && mkdir -p /data

FROM gcr.io/distroless/cc-debian12:nonroot AS runtime
COPY --from=builder /app/target/release/meshmend /usr/local/bin/meshmend
# distroless has no shell to create the folder later; 65532 is its `nonroot` user.
COPY --from=builder --chown=65532:65532 /data /data
ENV MESHMEND_BIND=0.0.0.0:8080 \
    MESHMEND_DATA_DIR=/data \
    MESHMEND_LOG_FORMAT=json
VOLUME ["/data"]
EXPOSE 8080
USER 65532:65532
# The binary checks itself (no curl in distroless): GET /healthz on MESHMEND_BIND.
HEALTHCHECK --interval=30s --timeout=5s --start-period=10s --retries=3 \
  CMD ["/usr/local/bin/meshmend", "serve", "--healthcheck"]
# Exec form: the binary is PID 1 and receives SIGTERM for the graceful shutdown (running
# jobs get MESHMEND_SHUTDOWN_GRACE_SECONDS, then go back to the queue). Give the container
# a stop timeout longer than that grace (docker stop -t / terminationGracePeriodSeconds).
ENTRYPOINT ["/usr/local/bin/meshmend"]
CMD ["serve"]
