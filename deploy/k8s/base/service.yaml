# Headless: DNS returns one A record per *ready* pod instead of a virtual IP.
# A ClusterIP Service balances TCP connections (L4), and gRPC multiplexes every
# stream over one long-lived HTTP/2 connection, so all of a client's sessions
# would pin to one pod. With the pod IPs, gRPC clients balance per stream:
#   target dns:///persona-server.persona.svc.cluster.local:50051
#   service config {"loadBalancingConfig": [{"round_robin": {}}]}
# (gRPC's default, pick_first, would still use one pod). Clients that cannot
# do that go through the Envoy example (../envoy/), which balances each new
# stream on least active requests.
apiVersion: v1
kind: Service
metadata:
  name: persona-server
  labels:
    app.kubernetes.io/name: persona-server
    app.kubernetes.io/part-of: persona-serve
spec:
  clusterIP: None
  # Pods at the session limit or draining turn NOT_SERVING on readiness and
  # leave DNS, so new streams go to pods with room.
  publishNotReadyAddresses: false
  selector:
    app.kubernetes.io/name: persona-server
  ports:
  - name: grpc
    port: 50051
    targetPort: grpc
    protocol: TCP
    appProtocol: kubernetes.io/h2c
---
# What Prometheus scrapes (servicemonitor.yaml), apart from the Service above
# because it must list every pod: ready or not, and terminating ones too. The
# Endpoints of a Service without publishNotReadyAddresses drop a pod as soon as
# it starts terminating, and persona_draining (the PersonaDrainTooLong alert)
# and the last seconds of a drain would never be scraped.
apiVersion: v1
kind: Service
metadata:
  name: persona-server-metrics
  labels:
    app.kubernetes.io/name: persona-server
    app.kubernetes.io/part-of: persona-serve
    app.kubernetes.io/component: metrics
spec:
  clusterIP: None
  publishNotReadyAddresses: true
  selector:
    app.kubernetes.io/name: persona-server
  ports:
  - name: metrics
    port: 9464
    targetPort: metrics
    protocol: TCP
    appProtocol: http
