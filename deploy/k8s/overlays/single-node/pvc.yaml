apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: gaitq-data
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 20Gi
