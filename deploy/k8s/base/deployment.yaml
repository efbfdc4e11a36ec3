apiVersion: apps/v1
kind: Deployment
metadata:
  name: persona-server
  labels:
    app.kubernetes.io/name: persona-server
    app.kubernetes.io/part-of: persona-serve
    app.kubernetes.io/component: inference
spec:
  # No replicas: the HorizontalPodAutoscaler owns the count, and a fixed value
  # here would reset it on every apply.
  revisionHistoryLimit: 5
  # New pods download a multi-GB image and load the model before they turn
  # ready; 15 minutes before a rollout is reported as stuck.
  progressDeadlineSeconds: 900
  minReadySeconds: 10
  strategy:
    type: RollingUpdate
    rollingUpdate:
      # Capacity never dips during a rollout: new pods start and turn ready
      # before old ones are told to drain. Old pods then stop taking new
      # sessions and finish their live streams (see terminationGracePeriodSeconds).
      maxSurge: 25%
      maxUnavailable: 0
  selector:
    matchLabels:
      app.kubernetes.io/name: persona-server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: persona-server
        app.kubernetes.io/part-of: persona-serve
        app.kubernetes.io/component: inference
    spec:
      automountServiceAccountToken: false  # The server never calls the API server.
      enableServiceLinks: false  # No *_SERVICE_HOST variables in the environment.
      # preStop sleep (10 s) + --drain_deadline_seconds (540 s, server.flags)
      # + --metrics_linger_seconds (15 s) + 35 s to cancel leftovers and exit, and room for the PersonaDrainTooLong
      # alert to fire before the kubelet's SIGKILL. tests/deploy checks the sum.
      terminationGracePeriodSeconds: 600
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001  # The image's persona user (Dockerfile).
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # Spread replicas so that one node or zone failure cuts as few live
      # streams as possible; soft, so scale-ups never wait on it.
      topologySpreadConstraints:
      - maxSkew: 1
        topologyKey: topology.kubernetes.io/zone
        whenUnsatisfiable: ScheduleAnyway
        labelSelector:
          matchLabels:
            app.kubernetes.io/name: persona-server
      - maxSkew: 1
        topologyKey: kubernetes.io/hostname
        whenUnsatisfiable: ScheduleAnyway
        labelSelector:
          matchLabels:
            app.kubernetes.io/name: persona-server
      containers:
      - name: persona-server
        # Set by the overlays' `images:` (kustomize edit set image
        # persona-serve=REGISTRY/persona-serve:TAG); docs/operations.md.
        image: persona-serve
        imagePullPolicy: IfNotPresent
        args:
        - --port=50051
        - --metrics_port=9464
        # libtorch would otherwise start one thread per *node* core, not per
        # core this pod may use, and oversubscribe the CPUs it shares.
        - --threads=$(PERSONA_THREADS)
        - --flagfile=/etc/persona/server.flags,/etc/persona/device.flags
        env:
        - name: PERSONA_THREADS
          valueFrom:
            resourceFieldRef:
              containerName: persona-server
              resource: requests.cpu
              divisor: "1"  # Whole cores, rounded up.
        # Also set in the image; repeated so that the manifest is right with
        # any image. libgomp's spinning threads otherwise steal OpenBLAS'
        # cores (2-3x slower inference measured).
        - name: OMP_WAIT_POLICY
          value: PASSIVE
        ports:
        - name: grpc
          containerPort: 50051
          protocol: TCP
        - name: metrics
          containerPort: 9464
          protocol: TCP
        resources:
          # No CPU limit: CFS throttling stalls a whole model call at the end
          # of each 100 ms period, which shows up as frame lag. The request
          # reserves the cores and sets --threads. Memory request = limit, so
          # node memory pressure never evicts a pod full of live sessions first.
          requests:
            cpu: "4"
            memory: 8Gi
          limits:
            memory: 8Gi
        # The model loads before the gRPC port opens; allow 5 minutes for a
        # cold node before liveness takes over.
        startupProbe:
          grpc:
            port: 50051
          periodSeconds: 5
          failureThreshold: 60
          timeoutSeconds: 3
        # Liveness asks the "" service (SERVING while the process runs). It is
        # lenient on purpose: a restart cuts every live stream on the pod.
        livenessProbe:
          grpc:
            port: 50051
          periodSeconds: 10
          timeoutSeconds: 5
          failureThreshold: 6
        # Readiness asks the GestureService name: NOT_SERVING at the session
        # limit and while draining, so the pod leaves the headless Service's
        # DNS and Envoy's rotation quickly and new streams go elsewhere.
        readinessProbe:
          grpc:
            port: 50051
            service: persona.v1.GestureService
          periodSeconds: 3
          timeoutSeconds: 2
          failureThreshold: 1
          successThreshold: 1
        lifecycle:
          # Endpoint removal reaches kube-proxy, CoreDNS and Envoy some seconds
          # after the pod starts terminating; keep accepting sessions until it
          # has, then SIGTERM starts the server's own drain.
          preStop:
            exec:
              command: ["/bin/sleep", "10"]
        securityContext:
          allowPrivilegeEscalation: false
          readOnlyRootFilesystem: true
          capabilities:
            drop: ["ALL"]
        volumeMounts:
        - name: flags
          mountPath: /etc/persona
          readOnly: true
        - name: resume-key
          mountPath: /etc/persona-resume
          readOnly: true
        - name: tmp
          mountPath: /tmp
      volumes:
      - name: flags
        configMap:
          name: persona-server-flags
      # The key every replica signs resume tokens with, so that a stream
      # whose connection drops continues on whichever pod its reconnect
      # reaches (docs/operations.md, "Resuming streams"). Created once per
      # cluster, never committed:
      #   head -c 32 /dev/urandom > key
      #   kubectl -n persona create secret generic persona-resume-key --from-file=key
      - name: resume-key
        secret:
          secretName: persona-resume-key
          defaultMode: 0440
      # libtorch and OpenBLAS may write scratch files; the root is read-only.
      - name: tmp
        emptyDir:
          sizeLimit: 1Gi
