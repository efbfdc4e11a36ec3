# Voluntary disruptions (node drains, cluster-autoscaler scale-down, upgrades)
# evict one pod at a time; each eviction is a normal graceful termination, so
# the pod drains its streams. maxUnavailable rather than minAvailable keeps
# the budget meaningful at any replica count the HPA picks.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: persona-server
  labels:
    app.kubernetes.io/name: persona-server
    app.kubernetes.io/part-of: persona-serve
spec:
  maxUnavailable: 1
  # A crash-looping pod serves nothing; do not let it block node drains.
  unhealthyPodEvictionPolicy: AlwaysAllow
  selector:
    matchLabels:
      app.kubernetes.io/name: persona-server
