# Recording rules for persona-server (metric names: docs/metrics.md).
# Names follow level:metric:operations. Quantiles come from the histograms'
# buckets summed over pods first, which is what makes them valid fleet-wide
# (summaries could not be aggregated); their resolution is the bucket layout
# of docs/metrics.md. Windows are 5m: with a 15 s scrape that is 20 samples.
groups:
- name: persona-latency
  rules:
  # Live streams only (traffic="live", StreamGestures): what an avatar's
  # viewer waits for. Generate jobs (traffic="batch") are counted apart.
  # First audio received -> first frame delivered, per session.
  - record: job:persona_first_frame_latency_seconds:p50_rate5m
    expr: histogram_quantile(0.50, sum by (job, le) (rate(persona_first_frame_latency_seconds_bucket{traffic="live"}[5m])))
  - record: job:persona_first_frame_latency_seconds:p95_rate5m
    expr: histogram_quantile(0.95, sum by (job, le) (rate(persona_first_frame_latency_seconds_bucket{traffic="live"}[5m])))
  - record: job:persona_first_frame_latency_seconds:p99_rate5m
    expr: histogram_quantile(0.99, sum by (job, le) (rate(persona_first_frame_latency_seconds_bucket{traffic="live"}[5m])))
  # Per frame: arrival of the audio that completes it -> its delivery.
  - record: job:persona_audio_to_frame_lag_seconds:p50_rate5m
    expr: histogram_quantile(0.50, sum by (job, le) (rate(persona_audio_to_frame_lag_seconds_bucket{traffic="live"}[5m])))
  - record: job:persona_audio_to_frame_lag_seconds:p95_rate5m
    expr: histogram_quantile(0.95, sum by (job, le) (rate(persona_audio_to_frame_lag_seconds_bucket{traffic="live"}[5m])))
  - record: job:persona_audio_to_frame_lag_seconds:p99_rate5m
    expr: histogram_quantile(0.99, sum by (job, le) (rate(persona_audio_to_frame_lag_seconds_bucket{traffic="live"}[5m])))
  # The same per profile: quality frames arrive about 4.3 s after their
  # audio, low_latency ones about 1 s and live ones about 0.15 s, so the
  # job-wide quantiles above are those of the mix a job serves.
  - record: job_profile:persona_first_frame_latency_seconds:p95_rate5m
    expr: histogram_quantile(0.95, sum by (job, profile, le) (rate(persona_first_frame_latency_seconds_bucket{traffic="live"}[5m])))
  - record: job_profile:persona_audio_to_frame_lag_seconds:p50_rate5m
    expr: histogram_quantile(0.50, sum by (job, profile, le) (rate(persona_audio_to_frame_lag_seconds_bucket{traffic="live"}[5m])))
  - record: job_profile:persona_audio_to_frame_lag_seconds:p95_rate5m
    expr: histogram_quantile(0.95, sum by (job, profile, le) (rate(persona_audio_to_frame_lag_seconds_bucket{traffic="live"}[5m])))

- name: persona-throughput
  rules:
  # Real-time factor: model seconds spent per second of audio received.
  # Above 1 the model cannot keep up with the audio and lag grows without
  # bound. From the counters, so any window can be taken; the
  # persona_realtime_factor gauge is the server's own 1-minute view.
  - record: instance:persona_realtime_factor:rate5m
    expr: |
      sum by (job, instance) (rate(persona_compute_seconds_total[5m]))
        /
      sum by (job, instance) (rate(persona_audio_seconds_total[5m]))
  - record: job:persona_realtime_factor:rate5m
    expr: |
      sum by (job) (rate(persona_compute_seconds_total[5m]))
        /
      sum by (job) (rate(persona_audio_seconds_total[5m]))
  - record: job:persona_frames:rate5m
    expr: sum by (job) (rate(persona_frames_total[5m]))

- name: persona-errors
  rules:
  # Failed session RPCs per session RPC handled. persona_rpcs_total counts
  # every StreamGestures and Generate call once when it ends, OK or not,
  # refused ones too (a call refused at the session limit opens no session,
  # so dividing by persona_sessions_total could give +Inf); every rpc x code
  # series exists from the start at 0.
  - record: job:persona_rpc_errors:ratio_rate5m
    expr: |
      sum by (job) (rate(persona_rpc_errors_total{rpc=~"StreamGestures|Generate"}[5m]))
        /
      sum by (job) (rate(persona_rpcs_total{rpc=~"StreamGestures|Generate"}[5m]))
  # Only the codes that mean the server failed (not the client's bad input,
  # cancellation or deadline, nor the session limit).
  - record: job:persona_rpc_server_errors:ratio_rate5m
    expr: |
      sum by (job) (rate(persona_rpc_errors_total{rpc=~"StreamGestures|Generate",code=~"INTERNAL|UNKNOWN|DATA_LOSS|UNIMPLEMENTED"}[5m]))
        /
      sum by (job) (rate(persona_rpcs_total{rpc=~"StreamGestures|Generate"}[5m]))

- name: persona-saturation
  rules:
  # Share of the --max_sessions limit in use, per pod and for the fleet.
  - record: instance:persona_sessions:saturation_ratio
    expr: persona_sessions_active / persona_sessions_max
  - record: job:persona_sessions:saturation_ratio
    expr: sum by (job) (persona_sessions_active) / sum by (job) (persona_sessions_max)
  # Windows waiting for the model per open session: each session has at most
  # one window queued, so a lasting ratio near 1 means nearly every session is
  # waiting on the device.
  - record: instance:persona_queue:per_session_ratio
    expr: persona_queue_depth / clamp_min(persona_sessions_active, 1)
