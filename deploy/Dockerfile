# gaitq's image. Two ways to get the binary:
#   build from source:            buildah bud -f deploy/Dockerfile --target runtime .
#   package a built one (CI):     cargo build --profile dist, then
#     buildah bud -f deploy/Dockerfile --build-arg BINARY_STAGE=prebuilt --target runtime .
# RUNTIME_BASE is any Debian bookworm base (a local one where no registry is
# reachable: see deploy/README.md).
ARG RUNTIME_BASE=debian:bookworm-slim
ARG BINARY_STAGE=build
# The built binary the prebuilt stage packages.
ARG BINARY=target/dist/gaitq

FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --profile dist --locked --bin gaitq

FROM scratch AS prebuilt
ARG BINARY
COPY ${BINARY} /src/target/dist/gaitq

# hadolint ignore=DL3006
FROM ${BINARY_STAGE} AS binary

# hadolint ignore=DL3006
FROM ${RUNTIME_BASE} AS runtime
COPY --from=binary /src/target/dist/gaitq /usr/local/bin/gaitq
COPY --chown=10001:10001 deploy/data/ /var/lib/gaitq/
# A numeric user, so that runAsNonRoot can check it; no shell is needed to run.
USER 10001:10001
WORKDIR /var/lib/gaitq
# Listening beyond loopback needs TLS and an authentication method (mount
# them and set GAITQ_TLS_CERT, GAITQ_TLS_KEY, GAITQ_JWKS_FILE or
# GAITQ_CLIENT_CA, GAITQ_JWT_ISSUER); health for probes is on the plaintext
# ops port.
ENV GAITQ_LISTEN=0.0.0.0:50051 \
    GAITQ_OPS_LISTEN=0.0.0.0:8081 \
    GAITQ_METRICS_LISTEN=0.0.0.0:9464 \
    GAITQ_DATABASE_URL=sqlite:///var/lib/gaitq/gaitq.db \
    GAITQ_LOG_FORMAT=json \
    GAITQ_DRAIN_SECONDS=20
EXPOSE 50051 8081 9464
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s \
    CMD ["/usr/local/bin/gaitq", "health", "--server", "http://127.0.0.1:8081"]
ENTRYPOINT ["/usr/local/bin/gaitq", "serve"]
