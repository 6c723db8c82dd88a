# Single node (the default): one container, embedded sled store.
#   HEATSEEK_ADMIN_KEY=… docker compose -f docker/compose.yaml up --build
#
# Several nodes sharing one PostgreSQL library (profile "multi"): two query
# nodes on host ports 7879 and 7880 and two ingest workers. Name the services,
# or the single-node `heatseek` (no profile, so always enabled) starts too:
#   HEATSEEK_ADMIN_KEY=… docker compose -f docker/compose.yaml --profile multi \
#     up --build query-1 query-2 worker-1 worker-2
# HEATSEEK_PG_PASSWORD sets the database password (default "heatseek"; it
# goes both to postgres and, unencoded, into the store URL: letters and digits
# only).

# Shared by the multi-node services (the same image as `heatseek`).
x-heatseek-image: &heatseek-image
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: heatseek

x-heatseek-multi: &heatseek-multi
  <<: *heatseek-image
  profiles: ["multi"]
  depends_on:
    postgres:
      condition: service_healthy
  restart: unless-stopped

x-store-url: &store-url postgres://heatseek:${HEATSEEK_PG_PASSWORD:-heatseek}@postgres:5432/heatseek

services:
  heatseek:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: heatseek
    ports:
      - "7878:7878"
    environment:
      # Without an admin key heatseek listens on loopback only, which inside
      # a container means unreachable: the key is required here.
      HEATSEEK_SERVER__ADMIN_KEY: ${HEATSEEK_ADMIN_KEY:?set HEATSEEK_ADMIN_KEY}
      HEATSEEK_SERVER__READ_KEY: ${HEATSEEK_READ_KEY:-}
      HEATSEEK_LOG: info
    volumes:
      - heatseek-data:/data
    stop_grace_period: 60s
    restart: unless-stopped

  # ---- profile "multi" ----------------------------------------------------
  postgres:
    image: postgres:15
    profiles: ["multi"]
    environment:
      POSTGRES_USER: heatseek
      POSTGRES_PASSWORD: ${HEATSEEK_PG_PASSWORD:-heatseek}
      POSTGRES_DB: heatseek
    volumes:
      - heatseek-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "heatseek", "-d", "heatseek"]
      interval: 5s
      timeout: 3s
      retries: 10
      start_period: 10s
    restart: unless-stopped

  # Query nodes: HTTP only (worker.threads = 0), queue and library in
  # PostgreSQL. The image's ENTRYPOINT is `heatseek` and its CMD `serve`.
  query-1: &query
    <<: *heatseek-multi
    ports:
      - "7879:7878"
    environment:
      HEATSEEK_STORE__URL: *store-url
      HEATSEEK_WORKER__THREADS: "0"
      HEATSEEK_SERVER__ADMIN_KEY: ${HEATSEEK_ADMIN_KEY:?set HEATSEEK_ADMIN_KEY}
      HEATSEEK_SERVER__READ_KEY: ${HEATSEEK_READ_KEY:-}
      HEATSEEK_LOG: info
    stop_grace_period: 60s

  query-2:
    <<: *query
    ports:
      - "7880:7878"

  # Ingest workers: `heatseek worker` (no HTTP). SIGTERM lets the current
  # task finish, hence the long grace period.
  worker-1: &worker
    <<: *heatseek-multi
    command: ["worker"]
    environment:
      HEATSEEK_STORE__URL: *store-url
      HEATSEEK_LOG: info
    # The image's HEALTHCHECK polls :7878/health, which a worker does not
    # serve: it would mark every worker unhealthy.
    healthcheck:
      disable: true
    stop_grace_period: 120s

  worker-2:
    <<: *worker

volumes:
  heatseek-data:
  heatseek-pg:
