# Helm values for prometheus-community/prometheus-adapter: serves
# persona_sessions_active through the custom metrics API
# (custom.metrics.k8s.io/v1beta1) for the HorizontalPodAutoscaler in
# ../base/hpa.yaml.
#
#   helm upgrade --install prometheus-adapter prometheus-community/prometheus-adapter \
#     --namespace monitoring -f deploy/k8s/prometheus-adapter/values.yaml \
#     --set prometheus.url=http://<prometheus service>.monitoring.svc
#   kubectl get --raw \
#     "/apis/custom.metrics.k8s.io/v1beta1/namespaces/persona/pods/*/persona_sessions_active"
#
# The series carry namespace and pod labels because the ServiceMonitor's
# targets do (the Prometheus Operator adds them); the rule maps those labels to
# Kubernetes objects so the HPA can ask "per pod of this Deployment".
prometheus:
  port: 9090
rules:
  # Only this rule: the adapter's default rules expose every series as a
  # metric, which is slow to list and not needed here.
  default: false
  custom:
  - seriesQuery: 'persona_sessions_active{namespace!="",pod!=""}'
    resources:
      overrides:
        namespace: { resource: namespace }
        pod: { resource: pod }
    name:
      matches: "^persona_sessions_active$"
      as: "persona_sessions_active"
    # A gauge: the current value per pod, no rate. max over the pod's series
    # guards against one pod briefly scraped twice during a relabel change.
    metricsQuery: 'max(<<.Series>>{<<.LabelMatchers>>}) by (<<.GroupBy>>)'
