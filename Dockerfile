# syntax=docker/dockerfile:1
# Multi-stage build: compile in the Rust image, run in a slim Debian as a non-root user
# with the SQLite database on a volume.

FROM rust:1-bookworm AS builder
# x86-64-v3 (AVX2, FMA) as in .cargo/config.toml; for an older x86-64 CPU:
#   docker build --build-arg TARGET_CPU=x86-64 .
ARG TARGET_CPU=x86-64-v3
WORKDIR /src
COPY . .
RUN if [ "$(uname -m)" = x86_64 ]; then export RUSTFLAGS="-C target-cpu=${TARGET_CPU}"; fi \
    && cargo build --release --locked --bin catapult \
    && strip target/release/catapult

FROM debian:bookworm-slim AS runtime
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin catapult \
    && mkdir -p /data && chown catapult:catapult /data
COPY --from=builder /src/target/release/catapult /usr/local/bin/catapult
USER catapult
WORKDIR /data
VOLUME /data
ENV CATAPULT_BIND=0.0.0.0:8080 \
    CATAPULT_DATABASE=/data/catapult.db \
    RUST_LOG=catapult=info,tower_http=info
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=3s --start-period=5s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
ENTRYPOINT ["catapult"]
CMD ["serve", "--bind", "0.0.0.0:8080", "--database", "/data/catapult.db"]
