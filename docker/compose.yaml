# `HEATSEEK_ADMIN_KEY=… docker compose -f docker/compose.yaml up --build`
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

volumes:
  heatseek-data:
