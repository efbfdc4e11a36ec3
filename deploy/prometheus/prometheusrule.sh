#!/usr/bin/env bash
# Prints rules/*.yml as Prometheus Operator PrometheusRule objects, so that
# the rule files stay the one source (promtool checks and tests them):
#   deploy/prometheus/prometheusrule.sh [NAMESPACE] | kubectl apply -f -
# A rule file is a map with one key, `groups:`; a PrometheusRule carries the
# same map as its spec, so each file is indented under `spec:` unchanged.
# kube-prometheus-stack loads PrometheusRules by its release label: set
# PERSONA_RULE_LABELS="release: <release name>" (one `key: value`).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
namespace="${1:-persona}"
extra_label="${PERSONA_RULE_LABELS:-}"

for file in "$here"/rules/*.yml; do
  name="persona-$(basename "$file" .yml)"
  echo "---"
  echo "# Generated from deploy/prometheus/rules/$(basename "$file") by prometheusrule.sh."
  echo "apiVersion: monitoring.coreos.com/v1"
  echo "kind: PrometheusRule"
  echo "metadata:"
  echo "  name: $name"
  echo "  namespace: $namespace"
  echo "  labels:"
  echo "    app.kubernetes.io/name: persona-server"
  echo "    app.kubernetes.io/part-of: persona-serve"
  [ -n "$extra_label" ] && echo "    $extra_label"
  echo "spec:"
  sed 's/^\(.\)/  \1/' "$file"
done
