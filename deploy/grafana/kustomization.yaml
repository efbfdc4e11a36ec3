# The dashboard as a ConfigMap for Grafana's dashboard sidecar (the default in
# kube-prometheus-stack, which loads ConfigMaps labelled grafana_dashboard=1):
#   kubectl apply -k deploy/grafana
# Elsewhere import persona-serve.json (Dashboards > New > Import); it asks for
# a Prometheus data source.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: monitoring
configMapGenerator:
- name: persona-serve-dashboard
  files:
  - persona-serve.json
  options:
    labels:
      grafana_dashboard: "1"
    # A stable name: the sidecar keys dashboards by ConfigMap, and nothing
    # references this one to roll.
    disableNameSuffixHash: true
