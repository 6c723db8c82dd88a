# heatseek in a container: `docker build -f docker/Dockerfile -t heatseek .`
# from the repository root, then `docker compose -f docker/compose.yaml up`.

# ---- build ----------------------------------------------------------------
FROM rust:1.85-bookworm AS build
WORKDIR /src
# Dependencies first, so that code changes do not rebuild them.
COPY Cargo.toml Cargo.lock ./
COPY crates crates
COPY migrations migrations
COPY config config
COPY src src
COPY tests tests
RUN cargo build --release --locked --bin heatseek \
 && strip target/release/heatseek

# ---- run ------------------------------------------------------------------
FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates curl \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin heatseek \
 && mkdir -p /data && chown heatseek /data
COPY --from=build /src/target/release/heatseek /usr/local/bin/heatseek
USER heatseek
WORKDIR /data
VOLUME ["/data"]
# Inside a container the server must listen on all interfaces, which
# heatseek allows only with an admin key: pass HEATSEEK_SERVER__ADMIN_KEY.
ENV HEATSEEK_DATA=/data/store \
    HEATSEEK_SERVER__BIND=0.0.0.0:7878
EXPOSE 7878
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s \
  CMD curl -fsS http://127.0.0.1:7878/health || exit 1
STOPSIGNAL SIGTERM
ENTRYPOINT ["heatseek"]
CMD ["serve"]
