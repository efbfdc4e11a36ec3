apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: persona-envoy
  labels:
    app.kubernetes.io/name: persona-envoy
    app.kubernetes.io/part-of: persona-serve
spec:
  maxUnavailable: 1
  unhealthyPodEvictionPolicy: AlwaysAllow
  selector:
    matchLabels:
      app.kubernetes.io/name: persona-envoy
