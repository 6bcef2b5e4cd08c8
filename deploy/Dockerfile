# Build and run gaitq in a container: docker build -f deploy/Dockerfile .
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin gaitq

FROM debian:bookworm-slim
RUN useradd --system --home /var/lib/gaitq gaitq && mkdir -p /var/lib/gaitq && chown gaitq /var/lib/gaitq
COPY --from=build /src/target/release/gaitq /usr/local/bin/gaitq
USER gaitq
WORKDIR /var/lib/gaitq
ENV GAITQ_LISTEN=0.0.0.0:50051 \
    GAITQ_DATABASE_URL=sqlite:///var/lib/gaitq/gaitq.db \
    GAITQ_LOG_FORMAT=json
EXPOSE 50051
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/gaitq", "serve"]
