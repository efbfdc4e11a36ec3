# shellcheck shell=bash
# Sourced by scripts that need a persona-server of their own on 127.0.0.1.
#
#   start_local_server BIN_DIR LOG [SERVER_FLAG...]   # sets $server (pid) and $port
#   stop_local_server
#
# The server runs on the embedded default model with a free gRPC port and no
# metrics listener; stop_local_server (or the EXIT trap it sets) ends it.

start_local_server() {
  local bin="$1" log="$2"
  shift 2
  "$bin/persona-server" --port=0 --metrics_port=-1 --listen_address=127.0.0.1 "$@" 2>"$log" &
  server=$!
  trap 'kill "$server" 2>/dev/null || true' EXIT
  port=""
  for _ in $(seq 1 100); do
    port="$(sed -n 's/.*grpc_port=\([0-9]*\).*/\1/p' "$log" | head -n 1)"
    [[ -n "$port" ]] && return 0
    sleep 0.2
  done
  echo "persona-server did not start:" >&2
  cat "$log" >&2
  exit 1
}

stop_local_server() {
  kill -TERM "$server"
  wait "$server" || true
  trap - EXIT
}
