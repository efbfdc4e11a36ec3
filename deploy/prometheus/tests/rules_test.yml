# promtool unit tests of recording.yml and alerts.yml:
#   promtool test rules deploy/prometheus/tests/rules_test.yml
# (ctest runs it: tests/deploy/CMakeLists.txt).
rule_files:
- ../rules/recording.yml
- ../rules/alerts.yml
evaluation_interval: 1m

tests:
# 60 live sessions a minute, every first frame between 2 s and 3 s: the
# quantiles interpolate linearly inside the (2, 3] bucket. Batch (Generate)
# sessions, all slower than 10 s here, must not move them.
- name: first-frame latency quantiles from the histogram buckets, live traffic only
  interval: 1m
  input_series:
  - series: 'persona_first_frame_latency_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",le="1"}'
    values: '0+0x10'
  - series: 'persona_first_frame_latency_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",le="2"}'
    values: '0+0x10'
  - series: 'persona_first_frame_latency_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",le="3"}'
    values: '0+30x10'
  - series: 'persona_first_frame_latency_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",le="+Inf"}'
    values: '0+30x10'
  # A second pod: the fleet quantile sums both pods' buckets first.
  - series: 'persona_first_frame_latency_seconds_bucket{job="persona-server",instance="b:9464",traffic="live",le="1"}'
    values: '0+0x10'
  - series: 'persona_first_frame_latency_seconds_bucket{job="persona-server",instance="b:9464",traffic="live",le="2"}'
    values: '0+0x10'
  - series: 'persona_first_frame_latency_seconds_bucket{job="persona-server",instance="b:9464",traffic="live",le="3"}'
    values: '0+30x10'
  - series: 'persona_first_frame_latency_seconds_bucket{job="persona-server",instance="b:9464",traffic="live",le="+Inf"}'
    values: '0+30x10'
  - series: 'persona_first_frame_latency_seconds_bucket{job="persona-server",instance="a:9464",traffic="batch",le="3"}'
    values: '0+0x10'
  - series: 'persona_first_frame_latency_seconds_bucket{job="persona-server",instance="a:9464",traffic="batch",le="+Inf"}'
    values: '0+120x10'
  promql_expr_test:
  - expr: job:persona_first_frame_latency_seconds:p50_rate5m
    eval_time: 10m
    exp_samples:
    - labels: 'job:persona_first_frame_latency_seconds:p50_rate5m{job="persona-server"}'
      value: 2.5
  - expr: job:persona_first_frame_latency_seconds:p95_rate5m
    eval_time: 10m
    exp_samples:
    - labels: 'job:persona_first_frame_latency_seconds:p95_rate5m{job="persona-server"}'
      value: 2.95

- name: real-time factor from the counters, and its alert
  interval: 1m
  input_series:
  # Pod a: 90 model seconds per 60 audio seconds (RTF 1.5): behind real time.
  - series: 'persona_compute_seconds_total{job="persona-server",instance="a:9464"}'
    values: '0+90x20'
  - series: 'persona_audio_seconds_total{job="persona-server",instance="a:9464"}'
    values: '0+60x20'
  # Pod b: 30 per 60 (RTF 0.5): fine, must not alert.
  - series: 'persona_compute_seconds_total{job="persona-server",instance="b:9464"}'
    values: '0+30x20'
  - series: 'persona_audio_seconds_total{job="persona-server",instance="b:9464"}'
    values: '0+60x20'
  promql_expr_test:
  - expr: instance:persona_realtime_factor:rate5m
    eval_time: 10m
    exp_samples:
    - labels: 'instance:persona_realtime_factor:rate5m{job="persona-server",instance="a:9464"}'
      value: 1.5
    - labels: 'instance:persona_realtime_factor:rate5m{job="persona-server",instance="b:9464"}'
      value: 0.5
  - expr: job:persona_realtime_factor:rate5m
    eval_time: 10m
    exp_samples:
    - labels: 'job:persona_realtime_factor:rate5m{job="persona-server"}'
      value: 1
  alert_rule_test:
  # The recorded series exists from 1m on; 5m `for` after that it fires.
  - alertname: PersonaRealtimeFactorAboveOne
    eval_time: 4m
    exp_alerts: []
  - alertname: PersonaRealtimeFactorAboveOne
    eval_time: 10m
    exp_alerts:
    - exp_labels:
        severity: critical
        job: persona-server
        instance: a:9464
      exp_annotations:
        summary: "persona-server a:9464 is slower than real time"
        description: >-
          Real-time factor 1.50 over 5 minutes (model seconds per audio
          second). Live streams on this pod fall further behind every second. Check
          persona_batch_size and persona_queue_depth: too many sessions for the device, or a
          GPU pod running on CPU.

- name: error ratio counts session RPCs only
  interval: 1m
  input_series:
  # 240 session RPCs a minute: 180 OK, 30 INTERNAL, 30 INVALID_ARGUMENT
  # (per-second rates that are exact binary fractions, so the sums do not
  # depend on the order Prometheus adds the series in).
  - series: 'persona_rpcs_total{job="persona-server",instance="a:9464",rpc="StreamGestures",code="OK"}'
    values: '0+120x20'
  - series: 'persona_rpcs_total{job="persona-server",instance="a:9464",rpc="Generate",code="OK"}'
    values: '0+60x20'
  - series: 'persona_rpcs_total{job="persona-server",instance="a:9464",rpc="StreamGestures",code="INTERNAL"}'
    values: '0+30x20'
  - series: 'persona_rpcs_total{job="persona-server",instance="a:9464",rpc="Generate",code="INVALID_ARGUMENT"}'
    values: '0+30x20'
  - series: 'persona_rpc_errors_total{job="persona-server",instance="a:9464",rpc="StreamGestures",code="INTERNAL"}'
    values: '0+30x20'
  - series: 'persona_rpc_errors_total{job="persona-server",instance="a:9464",rpc="Generate",code="INVALID_ARGUMENT"}'
    values: '0+30x20'
  # Not a session RPC: left out of the ratio.
  - series: 'persona_rpc_errors_total{job="persona-server",instance="a:9464",rpc="GetModelInfo",code="INTERNAL"}'
    values: '0+50x20'
  promql_expr_test:
  - expr: job:persona_rpc_errors:ratio_rate5m
    eval_time: 15m
    exp_samples:
    - labels: 'job:persona_rpc_errors:ratio_rate5m{job="persona-server"}'
      value: 0.25
  - expr: job:persona_rpc_server_errors:ratio_rate5m
    eval_time: 15m
    exp_samples:
    - labels: 'job:persona_rpc_server_errors:ratio_rate5m{job="persona-server"}'
      value: 0.125
  alert_rule_test:
  - alertname: PersonaServerErrors
    eval_time: 15m
    exp_alerts:
    - exp_labels:
        severity: critical
        job: persona-server
      exp_annotations:
        summary: "persona-server fails more than 1% of sessions itself"
        description: >-
          12.5% of sessions ended with INTERNAL, UNKNOWN, DATA_LOSS or
          UNIMPLEMENTED over 5 minutes. Read the server logs (level=error).
  - alertname: PersonaHighErrorRatio
    eval_time: 15m
    exp_alerts:
    - exp_labels:
        severity: warning
        job: persona-server
      exp_annotations:
        summary: "More than 5% of persona sessions end in an error"
        description: >-
          25% of StreamGestures and Generate sessions ended with a non-OK status over 5 minutes.
          The "Errors by code" panel tells client errors (INVALID_ARGUMENT, CANCELLED) from
          capacity (RESOURCE_EXHAUSTED) and server faults.

# A pod at its session limit refuses every new call: no session opens or
# ends, yet the ratio is finite (every refused call is an RPC handled), and
# the warning fires; the series exist at 0 from start-up, so rate() sees the
# first refusals.
- name: refused calls open no session but count in the error ratio
  interval: 1m
  input_series:
  - series: 'persona_sessions_total{job="persona-server",instance="a:9464",outcome="completed"}'
    values: '0+0x20'
  - series: 'persona_rpcs_total{job="persona-server",instance="a:9464",rpc="StreamGestures",code="OK"}'
    values: '0+0x20'
  - series: 'persona_rpcs_total{job="persona-server",instance="a:9464",rpc="StreamGestures",code="RESOURCE_EXHAUSTED"}'
    values: '0+0x3 0+30x16'
  - series: 'persona_rpc_errors_total{job="persona-server",instance="a:9464",rpc="StreamGestures",code="RESOURCE_EXHAUSTED"}'
    values: '0+0x3 0+30x16'
  # Created at 0 with the others: the server-error ratio is 0, not absent.
  - series: 'persona_rpc_errors_total{job="persona-server",instance="a:9464",rpc="StreamGestures",code="INTERNAL"}'
    values: '0+0x20'
  promql_expr_test:
  - expr: job:persona_rpc_errors:ratio_rate5m
    eval_time: 15m
    exp_samples:
    - labels: 'job:persona_rpc_errors:ratio_rate5m{job="persona-server"}'
      value: 1
  - expr: job:persona_rpc_server_errors:ratio_rate5m
    eval_time: 15m
    exp_samples:
    - labels: 'job:persona_rpc_server_errors:ratio_rate5m{job="persona-server"}'
      value: 0
  alert_rule_test:
  - alertname: PersonaHighErrorRatio
    eval_time: 16m
    exp_alerts:
    - exp_labels:
        severity: warning
        job: persona-server
      exp_annotations:
        summary: "More than 5% of persona sessions end in an error"
        description: >-
          100% of StreamGestures and Generate sessions ended with a non-OK status over 5 minutes.
          The "Errors by code" panel tells client errors (INVALID_ARGUMENT, CANCELLED) from
          capacity (RESOURCE_EXHAUSTED) and server faults.
  - alertname: PersonaServerErrors
    eval_time: 16m
    exp_alerts: []

- name: saturation near the session limit
  interval: 1m
  input_series:
  - series: 'persona_sessions_active{job="persona-server",instance="a:9464"}'
    values: '60x20'
  - series: 'persona_sessions_max{job="persona-server",instance="a:9464"}'
    values: '64x20'
  - series: 'persona_sessions_active{job="persona-server",instance="b:9464"}'
    values: '8x20'
  - series: 'persona_sessions_max{job="persona-server",instance="b:9464"}'
    values: '64x20'
  promql_expr_test:
  - expr: job:persona_sessions:saturation_ratio
    eval_time: 5m
    exp_samples:
    - labels: 'job:persona_sessions:saturation_ratio{job="persona-server"}'
      value: 0.53125
  alert_rule_test:
  - alertname: PersonaPodNearSessionLimit
    eval_time: 10m
    exp_alerts:
    - exp_labels:
        severity: warning
        job: persona-server
        instance: a:9464
      exp_annotations:
        summary: "persona-server a:9464 is at 93.75% of --max_sessions"
        description: >-
          Sessions active have stayed above 90% of persona_sessions_max for 5 minutes. New
          sessions on this pod will get RESOURCE_EXHAUSTED.
  - alertname: PersonaFleetNearSessionLimit
    eval_time: 20m
    exp_alerts: []

- name: drain past its deadline
  interval: 15s
  input_series:
  - series: 'persona_draining{job="persona-server",instance="a:9464"}'
    values: '1x60'
  - series: 'persona_draining{job="persona-server",instance="b:9464"}'
    values: '0x60'
  alert_rule_test:
  # Draining for 540 s (the drain deadline) is still normal.
  - alertname: PersonaDrainTooLong
    eval_time: 9m
    exp_alerts: []
  - alertname: PersonaDrainTooLong
    eval_time: 10m
    exp_alerts:
    - exp_labels:
        severity: warning
        job: persona-server
        instance: a:9464
      exp_annotations:
        summary: "persona-server a:9464 is still draining after its drain deadline"
        description: >-
          persona_draining has been 1 for longer than --drain_deadline_seconds. Its in-flight
          streams should have been cancelled and the process should have exited; it is stuck in
          shutdown and will be killed (SIGKILL) at terminationGracePeriodSeconds.

# Live-profile frames all between 0.25 s and 0.5 s late: p95 interpolates to
# 0.4875 s. Quality-profile frames 3-4 s late are normal for that profile
# and must not fire it.
- name: the live profile's lag alert, per profile
  interval: 1m
  input_series:
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",profile="live",le="0.25"}'
    values: '0+0x20'
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",profile="live",le="0.5"}'
    values: '0+600x20'
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",profile="live",le="+Inf"}'
    values: '0+600x20'
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",profile="quality",le="3"}'
    values: '0+0x20'
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",profile="quality",le="4"}'
    values: '0+600x20'
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",profile="quality",le="+Inf"}'
    values: '0+600x20'
  promql_expr_test:
  - expr: job_profile:persona_audio_to_frame_lag_seconds:p95_rate5m
    eval_time: 10m
    exp_samples:
    - labels: 'job_profile:persona_audio_to_frame_lag_seconds:p95_rate5m{job="persona-server",profile="live"}'
      value: 0.4875
    - labels: 'job_profile:persona_audio_to_frame_lag_seconds:p95_rate5m{job="persona-server",profile="quality"}'
      value: 3.95
  alert_rule_test:
  - alertname: PersonaLiveProfileLagHigh
    eval_time: 4m
    exp_alerts: []
  - alertname: PersonaLiveProfileLagHigh
    eval_time: 10m
    exp_alerts:
    - exp_labels:
        severity: warning
        job: persona-server
        profile: live
      exp_annotations:
        summary: "Live-profile persona streams lag 0.49 s behind their audio (p95)"
        description: >-
          The p95 of live-profile streams' audio-to-frame lag has stayed above 0.4 s for 5 minutes.
          Admission may be letting in more than the pod carries (lower --max_live_busy_share), or
          other work shares its cores; look at persona_live_streams_share and PersonaModelSaturated.
  - alertname: PersonaLiveLagHigh
    eval_time: 10m
    exp_alerts: []

- name: a saturated model, live lag and a queue backlog alert; batch lag does not
  interval: 1m
  input_series:
  # Pod a's worker is busy 95% of the time, pod b's 50%.
  - series: 'persona_model_busy_ratio{job="persona-server",instance="a:9464"}'
    values: '0.95+0x20'
  - series: 'persona_model_busy_ratio{job="persona-server",instance="b:9464"}'
    values: '0.5+0x20'
  # Live frames all between 8 s and 12 s late: p95 interpolates to 11.8 s.
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",le="8"}'
    values: '0+0x20'
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",le="12"}'
    values: '0+60x20'
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="a:9464",traffic="live",le="+Inf"}'
    values: '0+60x20'
  # Pod b: batch frames are late (nobody watches them), live ones are not.
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="b:9464",traffic="batch",le="8"}'
    values: '0+0x20'
  - series: 'persona_audio_to_frame_lag_seconds_bucket{job="persona-server",instance="b:9464",traffic="batch",le="+Inf"}'
    values: '0+6000x20'
  # Pod a: 8 of 10 sessions wait for the model; pod b: 1 of 10.
  - series: 'persona_queue_depth{job="persona-server",instance="a:9464"}'
    values: '8+0x20'
  - series: 'persona_sessions_active{job="persona-server",instance="a:9464"}'
    values: '10+0x20'
  - series: 'persona_queue_depth{job="persona-server",instance="b:9464"}'
    values: '1+0x20'
  - series: 'persona_sessions_active{job="persona-server",instance="b:9464"}'
    values: '10+0x20'
  promql_expr_test:
  - expr: instance:persona_queue:per_session_ratio
    eval_time: 10m
    exp_samples:
    - labels: 'instance:persona_queue:per_session_ratio{job="persona-server",instance="a:9464"}'
      value: 0.8
    - labels: 'instance:persona_queue:per_session_ratio{job="persona-server",instance="b:9464"}'
      value: 0.1
  alert_rule_test:
  - alertname: PersonaModelSaturated
    eval_time: 4m
    exp_alerts: []
  - alertname: PersonaModelSaturated
    eval_time: 10m
    exp_alerts:
    - exp_labels:
        severity: critical
        job: persona-server
        instance: a:9464
      exp_annotations:
        summary: "persona-server a:9464's model is saturated"
        description: >-
          The inference worker has been busy 95% of the time for 5
          minutes. Every further session adds lag to all of them: lower --max_sessions on this
          pod, add pods, or move Generate jobs elsewhere.
  - alertname: PersonaLiveLagHigh
    eval_time: 10m
    exp_alerts:
    - exp_labels:
        severity: critical
        job: persona-server
      exp_annotations:
        summary: "Live persona streams lag 11.8 s behind their audio (p95)"
        description: >-
          The p95 of live streams' audio-to-frame lag has stayed above 8 s for 5 minutes
          (traffic="live"; Generate jobs excluded). Look at PersonaModelSaturated and
          persona_queue_depth.
  - alertname: PersonaQueueBacklog
    eval_time: 10m
    exp_alerts:
    - exp_labels:
        severity: warning
        job: persona-server
        instance: a:9464
      exp_annotations:
        summary: "Half the sessions on persona-server a:9464 wait for the model"
        description: >-
          persona_queue_depth has stayed above half of persona_sessions_active for 5 minutes: the
          device cannot serve the windows as fast as the sessions produce them.
