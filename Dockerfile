# springlock-server in a small runtime image: non-root, the relay on 7777 (TCP, and QUIC on
# UDP), the admin endpoint (/metrics, /healthz, /readyz) on 9090, a health check that needs
# no HTTP client.
#   docker build -t springlock-server .
#   docker run --rm -p 7777:7777 -p 7777:7777/udp -p 127.0.0.1:9090:9090 \
#     -e SPRINGLOCK_SECRET springlock-server
# Built with the agones feature, so the same image runs in an Agones fleet (deploy/).

FROM rust:1-bookworm AS build
RUN apt-get update \
    && apt-get install -y --no-install-recommends protobuf-compiler \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p springlock-server --features agones --bin springlock-server

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin springlock
COPY --from=build /src/target/release/springlock-server /usr/local/bin/springlock-server
COPY deploy/springlock.toml /etc/springlock/springlock.toml
USER 10001
ENV SPRINGLOCK_CONFIG=/etc/springlock/springlock.toml \
    SPRINGLOCK_BIND=0.0.0.0:7777 \
    SPRINGLOCK_QUIC_BIND=0.0.0.0:7777 \
    SPRINGLOCK_ADMIN_BIND=0.0.0.0:9090 \
    SPRINGLOCK_LOG_FORMAT=json
EXPOSE 7777/tcp 7777/udp 9090/tcp
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s \
    CMD ["springlock-server", "health", "127.0.0.1:9090"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["springlock-server"]
