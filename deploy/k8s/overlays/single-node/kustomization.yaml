# A single-node trial: one replica, SQLite on a volume, no PostgreSQL.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
  - pvc.yaml
patches:
  - target:
      kind: Cluster
      name: gaitq-db
    patch: |
      $patch: delete
      apiVersion: postgresql.cnpg.io/v1
      kind: Cluster
      metadata:
        name: gaitq-db
  - target:
      kind: HorizontalPodAutoscaler
      name: gaitq
    patch: |
      $patch: delete
      apiVersion: autoscaling/v2
      kind: HorizontalPodAutoscaler
      metadata:
        name: gaitq
  - target:
      kind: Deployment
      name: gaitq
    patch: |
      - op: replace
        path: /spec/replicas
        value: 1
      - op: replace
        path: /spec/template/spec/containers/0/env/1
        value:
          name: GAITQ_DATABASE_URL
          value: sqlite:///var/lib/gaitq/gaitq.db
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value:
          name: data
          mountPath: /var/lib/gaitq
      - op: add
        path: /spec/template/spec/volumes/-
        value:
          name: data
          persistentVolumeClaim:
            claimName: gaitq-data
  - target:
      kind: Deployment
      name: gaitq
    patch: |
      apiVersion: apps/v1
      kind: Deployment
      metadata:
        name: gaitq
      spec:
        strategy:
          type: Recreate
