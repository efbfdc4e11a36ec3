# Alerts for persona-server. They read the recording rules of recording.yml,
# so load both files. Runbook notes: docs/operations.md, "Alerts".
groups:
- name: persona-alerts
  rules:
  - alert: PersonaModelSaturated
    # The signal of overload: the inference worker spent more than 90% of the
    # last minute in model calls. (The real-time factor cannot show it: with
    # the device saturated, model seconds stop growing while audio keeps
    # arriving, so the factor falls as sessions pile up.)
    expr: max by (job, instance) (persona_model_busy_ratio) > 0.9
    for: 5m
    labels:
      severity: critical
    annotations:
      summary: "persona-server {{ $labels.instance }}'s model is saturated"
      description: >-
        The inference worker has been busy {{ $value | humanizePercentage }} of the time for 5
        minutes. Every further session adds lag to all of them: lower --max_sessions on this
        pod, add pods, or move Generate jobs elsewhere.

  - alert: PersonaLiveLagHigh
    # Live frames normally arrive about 4.3 s after their audio in the quality
    # profile, about 1 s in low_latency and 0.2 s in live; 8 s at p95 is lag
    # piling up.
    expr: job:persona_audio_to_frame_lag_seconds:p95_rate5m > 8
    for: 5m
    labels:
      severity: critical
    annotations:
      summary: "Live persona streams lag {{ $value | printf \"%.1f\" }} s behind their audio (p95)"
      description: >-
        The p95 of live streams' audio-to-frame lag has stayed above 8 s for 5 minutes
        (traffic="live"; Generate jobs excluded). Look at PersonaModelSaturated and
        persona_queue_depth.

  - alert: PersonaLiveProfileLagHigh
    # The live profile's frames normally arrive about 0.15 s after their audio
    # (p95 within 0.25 s while admission keeps the pod within capacity); 0.4 s
    # is where a one-way delay stops being acceptable in conversation (ITU-T
    # G.114), and the lips visibly trail the voice.
    expr: job_profile:persona_audio_to_frame_lag_seconds:p95_rate5m{profile="live"} > 0.4
    for: 5m
    labels:
      severity: warning
    annotations:
      summary: "Live-profile persona streams lag {{ $value | printf \"%.2f\" }} s behind their audio (p95)"
      description: >-
        The p95 of live-profile streams' audio-to-frame lag has stayed above 0.4 s for 5 minutes.
        Admission may be letting in more than the pod carries (lower --max_live_busy_share), or
        other work shares its cores; look at persona_live_streams_share and PersonaModelSaturated.

  - alert: PersonaQueueBacklog
    expr: instance:persona_queue:per_session_ratio > 0.5
    for: 5m
    labels:
      severity: warning
    annotations:
      summary: "Half the sessions on persona-server {{ $labels.instance }} wait for the model"
      description: >-
        persona_queue_depth has stayed above half of persona_sessions_active for 5 minutes: the
        device cannot serve the windows as fast as the sessions produce them.

  - alert: PersonaRealtimeFactorAboveOne
    # Per pod: a session stays on its pod, so one slow pod is enough for its
    # clients' frame lag to grow without bound. This catches a device too slow
    # for even its first streams (a GPU pod on CPU); overload from too many
    # sessions is PersonaModelSaturated's.
    expr: instance:persona_realtime_factor:rate5m > 1
    for: 5m
    labels:
      severity: critical
    annotations:
      summary: "persona-server {{ $labels.instance }} is slower than real time"
      description: >-
        Real-time factor {{ $value | printf "%.2f" }} over 5 minutes (model seconds per audio
        second). Live streams on this pod fall further behind every second. Check
        persona_batch_size and persona_queue_depth: too many sessions for the device, or a
        GPU pod running on CPU.

  - alert: PersonaHighErrorRatio
    expr: job:persona_rpc_errors:ratio_rate5m > 0.05
    for: 10m
    labels:
      severity: warning
    annotations:
      summary: "More than 5% of persona sessions end in an error"
      description: >-
        {{ $value | humanizePercentage }} of StreamGestures and Generate sessions ended with a
        non-OK status over 5 minutes. The "Errors by code" panel tells client errors
        (INVALID_ARGUMENT, CANCELLED) from capacity (RESOURCE_EXHAUSTED) and server faults.

  - alert: PersonaServerErrors
    expr: job:persona_rpc_server_errors:ratio_rate5m > 0.01
    for: 5m
    labels:
      severity: critical
    annotations:
      summary: "persona-server fails more than 1% of sessions itself"
      description: >-
        {{ $value | humanizePercentage }} of sessions ended with INTERNAL, UNKNOWN, DATA_LOSS or
        UNIMPLEMENTED over 5 minutes. Read the server logs (level=error).

  - alert: PersonaPodNearSessionLimit
    # Readiness turns NOT_SERVING at the limit, so a full pod takes no new
    # streams; this says the fleet's balancing or the HPA is not keeping up.
    expr: instance:persona_sessions:saturation_ratio > 0.9
    for: 5m
    labels:
      severity: warning
    annotations:
      summary: "persona-server {{ $labels.instance }} is at {{ $value | humanizePercentage }} of --max_sessions"
      description: >-
        Sessions active have stayed above 90% of persona_sessions_max for 5 minutes. New
        sessions on this pod will get RESOURCE_EXHAUSTED.

  - alert: PersonaFleetNearSessionLimit
    expr: job:persona_sessions:saturation_ratio > 0.85
    for: 15m
    labels:
      severity: critical
    annotations:
      summary: "The persona-server fleet is at {{ $value | humanizePercentage }} of its session capacity"
      description: >-
        The HPA targets 75% of --max_sessions per pod; staying above 85% for 15 minutes means
        it cannot add pods (maxReplicas reached, no free GPU nodes, or the custom metric is
        missing: kubectl describe hpa persona-server).

  - alert: PersonaDrainTooLong
    # Draining is bounded by --drain_deadline_seconds (540 s in
    # deploy/k8s/base/server.flags): past it the server cancels what is left
    # and exits. 555 s = the deadline + one scrape, and still before the
    # kubelet's SIGKILL (10 s preStop + 555 s < 600 s grace period), so a
    # process stuck in shutdown is seen before it is killed.
    # tests/deploy checks these numbers against the manifests.
    expr: max by (job, instance) (persona_draining) == 1
    for: 555s
    # The pod disappears soon after; keep the alert long enough to be read.
    keep_firing_for: 15m
    labels:
      severity: warning
    annotations:
      summary: "persona-server {{ $labels.instance }} is still draining after its drain deadline"
      description: >-
        persona_draining has been 1 for longer than --drain_deadline_seconds. Its in-flight
        streams should have been cancelled and the process should have exited; it is stuck in
        shutdown and will be killed (SIGKILL) at terminationGracePeriodSeconds.

  - alert: PersonaTargetDown
    # Without this every rate-based alert above goes silent (no data) when the
    # server is down. `up` is the scrape's own series, not a server metric.
    expr: up{job="persona-server"} == 0
    for: 2m
    labels:
      severity: critical
    annotations:
      summary: "Prometheus cannot scrape persona-server {{ $labels.instance }}"
      description: "The /metrics endpoint on {{ $labels.instance }} has failed every scrape for 2 minutes."
