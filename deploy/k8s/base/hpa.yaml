apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: gaitq
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: gaitq
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 60
  behavior:
    scaleDown:
      # Each scale-down interrupts streams (gateways resume elsewhere).
      stabilizationWindowSeconds: 600
