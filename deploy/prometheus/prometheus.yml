# Prometheus configuration for a persona-server running locally (for example
# the image: docker run -p 50051:50051 -p 9464:9464 persona-serve:0.1.0-cpu):
#   prometheus --config.file=deploy/prometheus/prometheus.yml
# On Kubernetes the Prometheus Operator scrapes through
# deploy/k8s/base/servicemonitor.yaml instead and loads the same rules as
# PrometheusRule objects (prometheusrule.sh). Both give the target the job
# label persona-server, which the alerts and the dashboard use.
global:
  scrape_interval: 15s
  scrape_timeout: 10s
  # Rules use 5m windows; 15 s evaluation keeps the recorded series smooth.
  evaluation_interval: 15s

rule_files:
- rules/recording.yml
- rules/alerts.yml

scrape_configs:
- job_name: persona-server
  metrics_path: /metrics
  static_configs:
  - targets: ["localhost:9464"]
