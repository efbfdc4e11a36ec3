apiVersion: apps/v1
kind: Deployment
metadata:
  name: persona-envoy
  labels:
    app.kubernetes.io/name: persona-envoy
    app.kubernetes.io/part-of: persona-serve
    app.kubernetes.io/component: proxy
spec:
  replicas: 2
  revisionHistoryLimit: 5
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  selector:
    matchLabels:
      app.kubernetes.io/name: persona-envoy
  template:
    metadata:
      labels:
        app.kubernetes.io/name: persona-envoy
        app.kubernetes.io/part-of: persona-serve
        app.kubernetes.io/component: proxy
    spec:
      automountServiceAccountToken: false
      enableServiceLinks: false
      # Every live session through this proxy dies with it, so it drains like
      # persona-server does: preStop starts Envoy's graceful drain (GOAWAY to
      # every client connection, so new streams go to the other replicas) and
      # waits --drain-time-s while running streams finish; Envoy then exits.
      terminationGracePeriodSeconds: 600
      securityContext:
        runAsNonRoot: true
        runAsUser: 101  # The image's envoy user.
        runAsGroup: 101
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
      - maxSkew: 1
        topologyKey: kubernetes.io/hostname
        whenUnsatisfiable: ScheduleAnyway
        labelSelector:
          matchLabels:
            app.kubernetes.io/name: persona-envoy
      containers:
      - name: envoy
        image: envoyproxy/envoy:v1.31.2
        imagePullPolicy: IfNotPresent
        # Envoy itself, not the image's entrypoint script (which would switch
        # users; the pod already runs as the envoy user).
        command: ["envoy"]
        args:
        - --config-path
        - /etc/envoy/envoy.yaml
        - --disable-hot-restart  # Kubernetes replaces pods; no shared memory needed.
        - --drain-strategy
        - immediate
        - --drain-time-s
        - "540"
        - --log-level
        - info
        ports:
        - name: grpc
          containerPort: 8080
          protocol: TCP
        - name: ops
          containerPort: 8081
          protocol: TCP
        resources:
          requests:
            cpu: 500m
            memory: 256Mi
          limits:
            memory: 512Mi
        readinessProbe:
          httpGet:
            path: /ready
            port: ops
          periodSeconds: 3
          failureThreshold: 1
        livenessProbe:
          tcpSocket:
            port: grpc
          periodSeconds: 10
          failureThreshold: 6
        lifecycle:
          preStop:
            exec:
              # The image has bash but no curl: talk HTTP to the loopback-only
              # admin API over /dev/tcp. Fail readiness, start the graceful
              # drain, then wait out --drain-time-s.
              command:
              - /bin/bash
              - -c
              - |
                admin() {
                  exec 3<>/dev/tcp/127.0.0.1/9901 || return 1
                  printf 'POST %s HTTP/1.1\r\nHost: localhost\r\nContent-Length: 0\r\nConnection: close\r\n\r\n' "$1" >&3
                  cat <&3 >/dev/null
                  exec 3<&-
                }
                admin /healthcheck/fail
                admin '/drain_listeners?graceful'
                sleep 540
        securityContext:
          allowPrivilegeEscalation: false
          readOnlyRootFilesystem: true
          capabilities:
            drop: ["ALL"]
        volumeMounts:
        - name: config
          mountPath: /etc/envoy
          readOnly: true
      volumes:
      - name: config
        configMap:
          name: persona-envoy-config
