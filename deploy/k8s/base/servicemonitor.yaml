# Prometheus Operator scrape of every persona-server pod through the
# persona-server-metrics Service (service.yaml), which lists pods that are not
# ready or are terminating too, so persona_draining and saturation stay
# visible. jobLabel makes the job label persona-server (the Service's
# app.kubernetes.io/name), as in ../../prometheus/prometheus.yml; the rules,
# the alerts and the dashboard rely on it. kube-prometheus-stack selects
# ServiceMonitors by its release label: add `release: <release name>` to
# metadata.labels, or set serviceMonitorSelectorNilUsesHelmValues=false.
apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: persona-server
  labels:
    app.kubernetes.io/name: persona-server
    app.kubernetes.io/part-of: persona-serve
spec:
  jobLabel: app.kubernetes.io/name
  selector:
    matchLabels:
      app.kubernetes.io/name: persona-server
      app.kubernetes.io/component: metrics
  endpoints:
  - port: metrics
    path: /metrics
    interval: 15s
    scrapeTimeout: 10s
