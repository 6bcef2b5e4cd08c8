apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: gaitq
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/component: server
  policyTypes: ["Ingress", "Egress"]
  ingress:
    - ports:
        - port: 50051
    - ports:
        - port: 8081
        - port: 9464
      from:
        - namespaceSelector: {}
  egress:
    # The other replicas' gRPC port: a watch relayed to a session's server.
    - to:
        - podSelector:
            matchLabels:
              app.kubernetes.io/component: server
      ports:
        - port: 50051
    - to:
        - podSelector:
            matchLabels:
              cnpg.io/cluster: gaitq-db
      ports:
        - port: 5432
    - ports:
        - port: 53
          protocol: UDP
