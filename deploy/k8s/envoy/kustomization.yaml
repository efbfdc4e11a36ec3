# Optional L7 proxy for persona-server (see envoy.yaml for why). Applied next
# to an overlay, in the same namespace:
#   kubectl apply -k deploy/k8s/overlays/gpu && kubectl apply -k deploy/k8s/envoy
# Clients then use persona-envoy.persona.svc.cluster.local:8080 (or expose
# persona-envoy through a LoadBalancer: L4 in front of Envoy is fine, since
# Envoy balances each stream again).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
# envoy.yaml addresses persona-server.persona.svc.cluster.local: change both.
namespace: persona
resources:
- deployment.yaml
- service.yaml
- pdb.yaml
configMapGenerator:
- name: persona-envoy-config
  files:
  - envoy.yaml
