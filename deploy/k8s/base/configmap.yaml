apiVersion: v1
kind: ConfigMap
metadata:
  name: gaitq
data:
  GAITQ_LISTEN: "0.0.0.0:50051"
  GAITQ_OPS_LISTEN: "0.0.0.0:8081"
  GAITQ_METRICS_LISTEN: "0.0.0.0:9464"
  GAITQ_LOG_FORMAT: "json"
  # Streams still open 20 s after SIGTERM are saved as interrupted.
  GAITQ_DRAIN_SECONDS: "20"
  GAITQ_LEASE_SECONDS: "30"
  # Gateways' long-lived connections move to new pods after a scale-up.
  GAITQ_MAX_CONNECTION_AGE: "1800"
  GAITQ_TLS_CERT: "/etc/gaitq/tls/tls.crt"
  GAITQ_TLS_KEY: "/etc/gaitq/tls/tls.key"
  GAITQ_CLIENT_CA: "/etc/gaitq/client-ca/ca.crt"
  # Replicas relay watches to each other over mutual TLS: each checks the
  # other's gaitq-tls certificate for this name (pod IPs are in no
  # certificate); the certificate also carries spiffe://<td>/server/<id>
  # and clientAuth.
  GAITQ_RELAY_SERVER_NAME: "gaitq.gaitq.svc"
  GAITQ_JWKS_FILE: "/etc/gaitq/jwks/jwks.json"
  GAITQ_JWT_ISSUER: "https://idp.example.invalid"
  GAITQ_JWT_AUDIENCE: "gaitq"
