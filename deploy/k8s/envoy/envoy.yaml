# Envoy in front of persona-server: per-stream L7 balancing of long-lived
# gRPC streams for clients that cannot balance themselves (browsers through a
# gateway, clients outside the cluster, plain pick_first clients).
#
# Why: a Kubernetes ClusterIP Service balances TCP connections, and one gRPC
# connection carries every stream of a client, so its sessions would all pin
# to one pod. Envoy terminates the clients' HTTP/2 and picks an upstream pod
# for each new stream (least active streams), and a stream stays on its pod
# for its lifetime, which the stateful session needs.
#
# Every timeout below is set for hour-long sessions: Envoy's defaults (a 15 s
# route timeout, a 5 min stream idle timeout) would cut them.
admin:
  # Loopback only: the admin API can stop the proxy. The probe and
  # /stats/prometheus are exposed through the ops listener below instead.
  address:
    socket_address: { address: 127.0.0.1, port_value: 9901 }

static_resources:
  listeners:
  - name: grpc
    address:
      socket_address: { address: 0.0.0.0, port_value: 8080 }
    filter_chains:
    - filters:
      - name: envoy.filters.network.http_connection_manager
        typed_config:
          "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
          stat_prefix: grpc_ingress
          # gRPC clients speak HTTP/2 in clear text here (h2c); terminate TLS
          # in a filter chain transport_socket or at the cloud load balancer.
          codec_type: HTTP2
          http2_protocol_options:
            # Ping clients so that a meeting client that vanished without
            # closing its stream is detected in ~1 min, not at the idle timeout.
            connection_keepalive:
              interval: 30s
              timeout: 20s
          # No request/response bytes in either direction for this long ends
          # the stream. Live sessions send audio continuously and get frames
          # every window; the server's own --idle_timeout_seconds (30 s) is
          # shorter and ends a silent stream with a clear status first.
          stream_idle_timeout: 300s
          # Off (the default, stated): a stream may take hours to upload.
          request_timeout: 0s
          common_http_protocol_options:
            # A client connection with no streams at all is closed after 1 h.
            idle_timeout: 3600s
          access_log:
          - name: envoy.access_loggers.stdout
            typed_config:
              "@type": type.googleapis.com/envoy.extensions.access_loggers.stream.v3.StdoutAccessLog
          route_config:
            name: persona
            virtual_hosts:
            - name: persona
              domains: ["*"]
              routes:
              - match:
                  prefix: "/"
                  grpc: {}
                route:
                  cluster: persona_server
                  # 0s disables the 15 s default that would end every stream.
                  timeout: 0s
                  max_stream_duration:
                    # Just above the server's --max_stream_audio_seconds
                    # (14400 s): the server ends a too-long stream first, with
                    # OUT_OF_RANGE, instead of a proxy reset.
                    max_stream_duration: 14700s
                    # Clients' own grpc-timeout deadlines apply as they are.
                    grpc_timeout_header_max: 0s
                  # A stream refused before it started (pod full:
                  # RESOURCE_EXHAUSTED, pod draining: UNAVAILABLE) is retried
                  # once on another pod. Envoy retries only before the
                  # upstream's response headers, so a running session is never
                  # replayed.
                  retry_policy:
                    retry_on: resource-exhausted,unavailable,connect-failure,refused-stream
                    num_retries: 2
                    retry_host_predicate:
                    - name: envoy.retry_host_predicates.previous_hosts
                      typed_config:
                        "@type": type.googleapis.com/envoy.extensions.retry.host.previous_hosts.v3.PreviousHostsPredicate
                    host_selection_retry_max_attempts: 5
          http_filters:
          - name: envoy.filters.http.router
            typed_config:
              "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router

  # Probes and metrics for the proxy itself.
  - name: ops
    address:
      socket_address: { address: 0.0.0.0, port_value: 8081 }
    filter_chains:
    - filters:
      - name: envoy.filters.network.http_connection_manager
        typed_config:
          "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
          stat_prefix: ops
          route_config:
            name: ops
            virtual_hosts:
            - name: ops
              domains: ["*"]
              routes:
              - match: { path: "/stats/prometheus" }
                route: { cluster: envoy_admin }
          http_filters:
          # /ready answers 200, and 503 once the preStop hook has called
          # /healthcheck/fail, so the pod leaves the Service before it drains.
          - name: envoy.filters.http.health_check
            typed_config:
              "@type": type.googleapis.com/envoy.extensions.filters.http.health_check.v3.HealthCheck
              pass_through_mode: false
              headers:
              - name: ":path"
                string_match: { exact: "/ready" }
          - name: envoy.filters.http.router
            typed_config:
              "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router

  clusters:
  - name: persona_server
    # The headless Service's DNS name resolves to every ready pod's IP; each
    # becomes an upstream host. Re-resolve often so new pods take streams
    # within seconds of turning ready.
    type: STRICT_DNS
    dns_lookup_family: V4_ONLY
    dns_refresh_rate: 5s
    respect_dns_ttl: false
    load_assignment:
      cluster_name: persona_server
      endpoints:
      - lb_endpoints:
        - endpoint:
            address:
              socket_address:
                address: persona-server.persona.svc.cluster.local
                port_value: 50051
    # Per stream, the pod with fewer active streams of two picked at random
    # (power of two choices): sessions are long and of similar cost, so
    # active streams are the load.
    lb_policy: LEAST_REQUEST
    least_request_lb_config:
      choice_count: 2
    connect_timeout: 2s
    typed_extension_protocol_options:
      envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
        "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
        # gRPC needs HTTP/2 to the upstream too.
        explicit_http_config:
          http2_protocol_options: {}
        common_http_protocol_options:
          idle_timeout: 3600s
    # No HTTP/2 PING keepalive upstream: gRPC servers treat pings more often
    # than every 5 min as abuse (ping strikes) and close the connection. TCP
    # keepalive finds dead pods without that.
    upstream_connection_options:
      tcp_keepalive:
        keepalive_time: 60
        keepalive_interval: 10
        keepalive_probes: 3
    # The default thresholds (1024 concurrent requests per cluster) would cap
    # the whole fleet at 1024 live sessions; each pod limits itself
    # (--max_sessions), so these only guard the proxy.
    circuit_breakers:
      thresholds:
      - priority: DEFAULT
        max_connections: 10000
        max_pending_requests: 10000
        max_requests: 10000
        max_retries: 100
    # Active gRPC health checks on the readiness service name: a pod at its
    # session limit or draining answers NOT_SERVING and gets no new streams;
    # its live streams continue (removing a host never resets its streams).
    health_checks:
    - timeout: 2s
      interval: 3s
      no_traffic_interval: 5s
      unhealthy_threshold: 1
      healthy_threshold: 1
      grpc_health_check:
        service_name: persona.v1.GestureService
    common_lb_config:
      # Envoy's panic mode (default: more than half the hosts unhealthy)
      # would spread new streams over full pods too; with it off they go to
      # the pods with room, or fail fast with UNAVAILABLE when none has.
      healthy_panic_threshold: { value: 0 }
    outlier_detection:
      # Connection failures and resets, not gRPC statuses (those are the
      # server's answers, and the health check covers a full pod).
      consecutive_gateway_failure: 5
      enforcing_consecutive_gateway_failure: 100
      interval: 10s
      base_ejection_time: 30s
      max_ejection_percent: 50

  - name: envoy_admin
    type: STATIC
    connect_timeout: 1s
    load_assignment:
      cluster_name: envoy_admin
      endpoints:
      - lb_endpoints:
        - endpoint:
            address:
              socket_address: { address: 127.0.0.1, port_value: 9901 }
