#!/usr/bin/python3
"""Prometheus scrapes persona-server and answers a first-frame-latency quantile.

Starts the real Prometheus server (Debian's /usr/bin/prometheus) on loopback
with a temporary data directory, a 1 s scrape interval and the repository's
rule files, pointed at a target, then asks its HTTP API for

  histogram_quantile(0.5, sum by (le) (rate(persona_first_frame_latency_seconds_bucket[1m])))

and the recording rule job:persona_first_frame_latency_seconds:p50_rate5m,
and requires numbers.

  --bin-dir DIR    (ctest, label integration) the target is a real
                   persona-server from DIR, started with --port=0
                   --metrics_port=0; audio is streamed through it with
                   persona-client stream. Exits 77 (skipped) only when
                   DIR/persona-server does not exist.
  --fake-metrics   (ctest, label deploy) the target is a page generated from
                   docs/metrics.md. Proves the scrape and query half, and in
                   addition that every recording rule yields a series and that
                   every dashboard query is valid PromQL.

Standard library only (with deploylib's non-YAML readers).
"""

import argparse
import http.server
import json
import math
import os
import random
import re
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
import wave

import deploylib as lib

RULES = [lib.path("deploy", "prometheus", "rules", f) for f in ("recording.yml", "alerts.yml")]
SAMPLE = lib.path("models", "samples", "sample_utterance.flac")
JOB = "persona-server"
QUANTILE = "histogram_quantile(0.5, sum by (le) (rate(persona_first_frame_latency_seconds_bucket[1m])))"
RECORDED = f'job:persona_first_frame_latency_seconds:p50_rate5m{{job="{JOB}"}}'
SKIP = 77


def log(message):
    print(f"[{time.strftime('%H:%M:%S')}] {message}", flush=True)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Prometheus:
    """A Prometheus server scraping one target, in a temporary directory."""

    def __init__(self, binary, workdir, target):
        self.binary, self.workdir, self.target = binary, workdir, target
        self.process, self.url = None, None

    def start(self):
        config = os.path.join(self.workdir, "prometheus.yml")
        with open(config, "w") as f:
            f.write("global:\n  scrape_interval: 1s\n  scrape_timeout: 1s\n  evaluation_interval: 1s\n"
                    "rule_files:\n" + "".join(f"- {json.dumps(r)}\n" for r in RULES) +
                    f"scrape_configs:\n- job_name: {JOB}\n  static_configs:\n"
                    f"  - targets: [{json.dumps(self.target)}]\n")
        for attempt in range(3):
            port = free_port()
            self.url = f"http://127.0.0.1:{port}"
            self.log_path = os.path.join(self.workdir, f"prometheus-{attempt}.log")
            with open(self.log_path, "w") as log_file:
                self.process = subprocess.Popen(
                    [self.binary, f"--config.file={config}",
                     f"--storage.tsdb.path={os.path.join(self.workdir, f'data-{attempt}')}",
                     f"--web.listen-address=127.0.0.1:{port}", "--storage.tsdb.retention.time=1h"],
                    stdout=log_file, stderr=subprocess.STDOUT)
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and self.process.poll() is None:
                try:
                    with urllib.request.urlopen(f"{self.url}/-/ready", timeout=2) as r:
                        if r.status == 200:
                            log(f"prometheus ready on {self.url}, scraping {self.target}")
                            return
                except (urllib.error.URLError, ConnectionError, socket.timeout):
                    time.sleep(0.3)
            self.stop()
            log(f"prometheus did not start (attempt {attempt + 1}); its log:\n{self.tail()}")
        raise RuntimeError("prometheus would not start")

    def tail(self, lines=30):
        with open(self.log_path) as f:
            return "".join(f.readlines()[-lines:])

    def query(self, expr):
        """(status, [(labels, value)]) of an instant query; status "error: ..." on failure."""
        url = f"{self.url}/api/v1/query?" + urllib.parse.urlencode({"query": expr})
        try:
            with urllib.request.urlopen(url, timeout=10) as r:
                body = json.load(r)
        except urllib.error.HTTPError as e:
            body = json.load(e)
        if body.get("status") != "success":
            return f"error: {body.get('errorType')}: {body.get('error')}", []
        data = body["data"]
        if data["resultType"] == "scalar":
            return "success", [({}, float(data["result"][1]))]
        return "success", [(s["metric"], float(s["value"][1])) for s in data["result"]]

    def wait_for_number(self, expr, seconds):
        """The first finite value of expr within `seconds`, else None."""
        deadline, last = time.monotonic() + seconds, None
        while time.monotonic() < deadline:
            status, samples = self.query(expr)
            finite = [v for _, v in samples if math.isfinite(v)]
            if status == "success" and finite:
                return finite[0]
            last = (status, samples)
            time.sleep(1)
        log(f"no number for {expr} after {seconds} s; last answer: {last}")
        return None

    def wait_for_target_up(self, seconds=30):
        if self.wait_for_number(f'up{{job="{JOB}"}} == 1', seconds) is None:
            raise RuntimeError(f"prometheus never scraped {self.target} successfully:\n"
                               + json.dumps(self.targets(), indent=1))

    def targets(self):
        with urllib.request.urlopen(f"{self.url}/api/v1/targets", timeout=10) as r:
            return [{k: t.get(k) for k in ("scrapeUrl", "health", "lastError")} for t in json.load(r)["data"]["activeTargets"]]

    def stop(self):
        if self.process and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def first_frame_quantiles(prometheus):
    """Failures unless the raw quantile query and its recording rule give numbers."""
    failures = []
    for expr in (QUANTILE, RECORDED):
        value = prometheus.wait_for_number(expr, 30)
        log(f"{expr} = {value}")
        if value is None:
            failures.append(f"Prometheus has no number for {expr}")
    return failures


def report(test, failures):
    for failure in failures:
        print(f"FAIL {failure}")
    log(f"{test} " + ("failed" if failures else "passed"))
    return 1 if failures else 0


# ---------------------------------------------------------------- fake target

LABEL_VALUES = {"outcome": "completed", "rpc": "StreamGestures", "code": "INTERNAL", "traffic": "live"}


def fake_page(metrics, elapsed):
    """Exposition text where counters and histograms grow with time."""
    lines = []
    buckets = [0.1, 0.25, 0.5, 1, 2, 3, 4, 5, 7.5, 10]
    for name, info in sorted(metrics.items()):
        kind = info["type"]
        label_text = ",".join(f'{k}="{LABEL_VALUES.get(k, "x")}"' for k in sorted(info["labels"]))
        lines.append(f"# TYPE {name} {kind}")
        if kind == "histogram":
            count = int(elapsed * 10)
            for le in buckets:
                # A tenth of the observations at or below 1, all at or below 5.
                share = 0 if le < 1 else (0.1 if le < 5 else 1)
                lines.append(f'{name}_bucket{{{label_text + "," if label_text else ""}le="{le}"}} {int(count * share)}')
            lines.append(f'{name}_bucket{{{label_text + "," if label_text else ""}le="+Inf"}} {count}')
            lines.append(f"{name}_sum{{{label_text}}} {count * 3.0}")
            lines.append(f"{name}_count{{{label_text}}} {count}")
        elif kind == "counter":
            lines.append(f"{name}{{{label_text}}} {elapsed * (0.5 if 'compute' in name else 1.0):.3f}")
        else:
            value = {"persona_sessions_max": 64, "persona_sessions_active": 12, "persona_draining": 0}.get(name, 1)
            lines.append(f"{name}{{{label_text}}} {value}")
    return "\n".join(lines) + "\n"


def serve_fake_metrics():
    metrics = lib.documented_metrics()
    started = time.monotonic()

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            if self.path != "/metrics":
                self.send_error(404)
                return
            body = fake_page(metrics, time.monotonic() - started).encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/plain; version=0.0.4")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    log(f"fake /metrics with {len(metrics)} documented metrics on 127.0.0.1:{server.server_address[1]}")
    return server


def recording_rule_names():
    names = []
    for file in RULES:
        with open(file) as f:
            names += re.findall(r"^\s*-\s*record:\s*(\S+)", f.read(), re.MULTILINE)
    return names


def dashboard_queries():
    """The dashboard's queries with its variables set to match everything."""
    substitutions = {"$__rate_interval": "1m", "${job}": ".+", "$job": ".+", "${instance}": ".+", "$instance": ".+"}
    out = []
    for where, expr in lib.dashboard_exprs(lib.load_dashboard()):
        # A variable's label_values(SELECTOR, label) lists SELECTOR's series.
        expr = re.sub(r"^label_values\((.+),\s*\w+\)$", r"\1", expr)
        for key, value in substitutions.items():
            expr = expr.replace(key, value)
        out.append((where, expr))
    return out


def run_fake(prometheus_binary, workdir):
    fake = serve_fake_metrics()
    prometheus = Prometheus(prometheus_binary, workdir, f"127.0.0.1:{fake.server_address[1]}")
    failures = []
    try:
        prometheus.start()
        prometheus.wait_for_target_up()
        failures += first_frame_quantiles(prometheus)
        for name in recording_rule_names():
            if prometheus.wait_for_number(name, 15) is None:
                failures.append(f"recording rule {name} yields no finite sample from the documented metrics")
        for where, expr in dashboard_queries():
            status, samples = prometheus.query(expr)
            if status != "success":
                failures.append(f"dashboard {where}: {expr}: {status}")
            elif not samples:
                failures.append(f"dashboard {where}: {expr}: no data from the documented metrics")
        rules = json.load(urllib.request.urlopen(f"{prometheus.url}/api/v1/rules", timeout=10))["data"]["groups"]
        unhealthy = [r["name"] for g in rules for r in g["rules"] if r.get("health") not in ("ok", "unknown")]
        if unhealthy:
            failures.append(f"rules that failed to evaluate: {unhealthy}")
    finally:
        prometheus.stop()
        fake.shutdown()
    return report("fake-target scrape test", failures)


# ---------------------------------------------------------------- real target

def test_audio(workdir):
    if os.path.isfile(SAMPLE):
        return SAMPLE
    # No sample utterance committed yet: 4 s of a gliding tone with noise,
    # 16 kHz mono 16-bit, which the server's data layer reads like speech.
    path = os.path.join(workdir, "tone.wav")
    rate, rng = 16000, random.Random(7)
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        frames = bytearray()
        phase = 0.0
        for n in range(rate * 4):
            phase += 2 * math.pi * (180 + 60 * math.sin(2 * math.pi * n / rate)) / rate
            sample = 0.3 * math.sin(phase) * (0.6 + 0.4 * math.sin(2 * math.pi * 3 * n / rate)) + rng.gauss(0, 0.03)
            frames += struct.pack("<h", max(-32767, min(32767, int(sample * 32767))))
        w.writeframes(bytes(frames))
    log(f"{SAMPLE} is missing; generated {path}")
    return path


class Server:
    """persona-server on free ports; its log goes to a file."""

    def __init__(self, binary, workdir):
        self.binary, self.log_path = binary, os.path.join(workdir, "persona-server.log")
        self.grpc_port = self.metrics_port = self.process = None

    def start(self, seconds=300):
        env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
        self.process = subprocess.Popen(
            [self.binary, "--port=0", "--metrics_port=0", "--listen_address=127.0.0.1",
             "--drain_deadline_seconds=5"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
        ready = threading.Event()

        def pump():
            with open(self.log_path, "w") as log_file:
                for line in self.process.stderr:
                    log_file.write(line)
                    log_file.flush()
                    m = re.search(r"\bgrpc_port=(\d+).*\bmetrics_port=(\d+)", line)
                    if m and not ready.is_set():
                        self.grpc_port, self.metrics_port = int(m.group(1)), int(m.group(2))
                        ready.set()
            ready.set()

        threading.Thread(target=pump, daemon=True).start()
        stderr_closed = ready.wait(seconds) and self.grpc_port is None
        if self.grpc_port is None:
            if stderr_closed:
                try:
                    how = f"exited with status {self.process.wait(10)}"
                except subprocess.TimeoutExpired:
                    how = "closed its stderr"
            else:
                how = f"logged nothing usable in {seconds} s"
            raise RuntimeError(f"persona-server {how} without logging grpc_port= and metrics_port=; "
                               f"its log:\n{self.tail()}")
        log(f"persona-server up: grpc_port={self.grpc_port} metrics_port={self.metrics_port}")

    def tail(self, lines=40):
        try:
            with open(self.log_path) as f:
                return "".join(f.readlines()[-lines:])
        except OSError:
            return ""

    def stop(self):
        """SIGTERM; the documented drain ends in exit status 0."""
        if self.process is None:
            return 0
        if self.process.poll() is not None:
            return self.process.returncode
        self.process.send_signal(signal.SIGTERM)
        try:
            return self.process.wait(60)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            return "killed after 60 s"


def stream(client, server, audio, out):
    command = [client, "stream", f"--server=127.0.0.1:{server.grpc_port}", f"--audio={audio}",
               f"--out={out}", "--as_fast_as_possible"]
    log("running " + " ".join(command))
    started = time.monotonic()
    result = subprocess.run(command, capture_output=True, text=True, timeout=900)
    log(f"persona-client exited {result.returncode} after {time.monotonic() - started:.1f} s")
    if result.returncode != 0 or not os.path.isfile(out):
        raise RuntimeError(f"persona-client stream failed ({result.returncode}):\n{result.stdout}{result.stderr}\n"
                           f"server log:\n{server.tail()}")


def run_real(bin_dir, prometheus_binary, workdir):
    server_binary = os.path.join(bin_dir, "persona-server")
    client_binary = os.path.join(bin_dir, "persona-client")
    if not os.path.isfile(server_binary):
        print(f"SKIP: {server_binary} is not built")
        return SKIP
    if not os.path.isfile(client_binary):
        print(f"FAIL: {client_binary} is not built (persona-server is)")
        return 1
    audio = test_audio(workdir)
    server = Server(server_binary, workdir)
    prometheus = None
    failures = []
    try:
        server.start()
        prometheus = Prometheus(prometheus_binary, workdir, f"127.0.0.1:{server.metrics_port}")
        prometheus.start()
        prometheus.wait_for_target_up()
        # rate() needs the histogram scraped before and after a session ends.
        # If the server only exports the series after its first observation,
        # the first session creates it and a second one makes it move.
        time.sleep(2)
        _, before = prometheus.query("persona_first_frame_latency_seconds_count")
        stream(client_binary, server, audio, os.path.join(workdir, "out-1.npz"))
        if not before:
            log("the histogram had no series before the first session; streaming a second one")
            if prometheus.wait_for_number("persona_first_frame_latency_seconds_count > 0", 30) is None:
                failures.append("persona_first_frame_latency_seconds_count never appeared after a session")
            stream(client_binary, server, audio, os.path.join(workdir, "out-2.npz"))
        failures += first_frame_quantiles(prometheus)
        frames = prometheus.wait_for_number("persona_frames_total > 0", 10)
        if frames is None:
            failures.append("persona_frames_total did not count the streamed frames")
    finally:
        if prometheus:
            prometheus.stop()
        status = server.stop()
        if status != 0:
            failures.append(f"persona-server did not exit 0 after SIGTERM (drain): {status}")
    if failures:
        print(f"persona-server log (tail):\n{server.tail()}")
    return report("scrape integration test", failures)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--bin-dir", help="directory with persona-server and persona-client")
    mode.add_argument("--fake-metrics", action="store_true", help="scrape a generated page instead")
    parser.add_argument("--prometheus", default="/usr/bin/prometheus")
    parser.add_argument("--keep", action="store_true", help="keep the temporary directory (logs, TSDB)")
    options = parser.parse_args()
    if not os.access(options.prometheus, os.X_OK):
        print(f"FAIL: {options.prometheus} not found (Debian package prometheus, scripts/packages/test.txt)")
        return 1
    workdir = tempfile.mkdtemp(prefix="persona-prometheus-", dir=os.environ.get("TEST_TMPDIR"))
    try:
        if options.fake_metrics:
            return run_fake(options.prometheus, workdir)
        return run_real(options.bin_dir, options.prometheus, workdir)
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as e:
        print(f"FAIL: {e}")
        return 1
    finally:
        if options.keep:
            log(f"kept {workdir}")
        else:
            subprocess.run(["rm", "-rf", workdir])


if __name__ == "__main__":
    sys.exit(main())
