apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: persona-server
spec:
  # Bounded by the GPUs the node pool can provide.
  maxReplicas: 16
  metrics:
  - type: Pods
    pods:
      metric:
        name: persona_sessions_active
      target:
        # 75% of the gpu overlay's --max_sessions=64 (device.flags).
        type: AverageValue
        averageValue: "48"
