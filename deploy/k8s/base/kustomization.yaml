# persona-server base: CPU-sane defaults that the cpu and gpu overlays adjust.
# Apply an overlay, not the base: kubectl apply -k deploy/k8s/overlays/cpu
# Prerequisites (docs/operations.md, "Kubernetes"): Kubernetes >= 1.27 (native
# gRPC probes are GA there), the Prometheus Operator CRDs (ServiceMonitor) and
# prometheus-adapter serving persona_sessions_active (../prometheus-adapter/).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: persona
resources:
- namespace.yaml
- deployment.yaml
- service.yaml
- hpa.yaml
- pdb.yaml
- servicemonitor.yaml
# The server reads these with --flagfile. A generated name (content hash
# suffix) makes every flag change roll the Deployment, like an image change.
configMapGenerator:
- name: persona-server-flags
  files:
  - server.flags
  - device.flags
