# PostgreSQL by the CloudNativePG operator (installed separately): three
# instances with failover; clients connect over TLS to gaitq-db-rw; the
# app user's URL is in the Secret gaitq-db-app (key uri).
apiVersion: postgresql.cnpg.io/v1
kind: Cluster
metadata:
  name: gaitq-db
spec:
  instances: 3
  storage:
    size: 100Gi
  bootstrap:
    initdb:
      database: gaitq
      owner: gaitq
  postgresql:
    parameters:
      ssl_min_protocol_version: TLSv1.3
