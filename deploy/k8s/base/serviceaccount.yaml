apiVersion: v1
kind: ServiceAccount
metadata:
  name: gaitq
automountServiceAccountToken: false
