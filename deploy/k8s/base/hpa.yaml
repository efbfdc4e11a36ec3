# Scales on live sessions per pod, the real unit of load: CPU or GPU
# utilisation lags and saturates, sessions do not. persona_sessions_active
# reaches the custom metrics API through prometheus-adapter
# (../prometheus-adapter/values.yaml has the rule).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: persona-server
  labels:
    app.kubernetes.io/name: persona-server
    app.kubernetes.io/part-of: persona-serve
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: persona-server
  # Two pods keep serving through a node loss or an eviction (pdb.yaml).
  minReplicas: 2
  maxReplicas: 20
  metrics:
  - type: Pods
    pods:
      metric:
        name: persona_sessions_active
      target:
        # 75% of --max_sessions (device.flags): headroom for the sessions that
        # arrive while a new pod starts. tests/deploy keeps it below the limit.
        type: AverageValue
        averageValue: "12"
  behavior:
    # Meetings start in waves; add pods at once.
    scaleUp:
      stabilizationWindowSeconds: 0
      selectPolicy: Max
      policies:
      - type: Percent
        value: 100
        periodSeconds: 60
      - type: Pods
        value: 4
        periodSeconds: 60
    # Removing a pod drains its live streams for up to 9 minutes; shrink
    # slowly and only after load has stayed low.
    scaleDown:
      stabilizationWindowSeconds: 900
      selectPolicy: Min
      policies:
      - type: Pods
        value: 1
        periodSeconds: 300
