#!/usr/bin/python3
"""Soak benchmark: real-time streams for minutes beside clients that misbehave.

    scripts/soak.py --bin-dir build/bin [--sessions 32] [--minutes 10] [--out build/soak]

Starts persona-server (its embedded default model, default flags) and
  * `--sessions` healthy persona-client streams (quality profile, 20 ms
    chunks at real-time pace), each as long as the soak;
and, every `--fault_period` seconds, one client of each faulty kind:
  * vanish: streams, then is killed (SIGKILL) after 5 s;
  * stopped: streams, then is frozen (SIGSTOP: it neither sends nor reads)
    after 3 s, for 70 s, then killed;
  * fast: sends a 20 s file as fast as the server takes it;
  * one_byte: sends 1 s of PCM16 audio in 1-byte messages (Python grpcio).
It samples the server's RSS and thread count every 10 s and its
audio-to-frame lag histogram (live traffic) every minute, and reports:
frames lost (admitted healthy, fast and one_byte sessions: frames received
against round(30 x audio seconds); a stream admission refuses as it opens
is counted as refused, not failed), RSS at start, after 1 minute, at the end of the
load and after every client is done,
threads, lag percentiles per minute, each client kind's outcomes. Writes
soak.json to --out. Exits 1 when a frame was lost, a healthy or fast
client failed, or RSS at the end of the load differs from RSS after 1
minute by more than 5 %. The figures belong in docs/performance.md ("Soak"); they are not
a test (a 10-minute run).

The audio: --audio (a 16 kHz PCM16 or float WAV) tiled to length, else BEAT2's
2_scott_0_1_1.wav from ../shared/fixtures when present, else a synthetic
speech-like signal.
"""

import argparse
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
import wave

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "tests", "testing"))
from persona_server import Server  # noqa: E402  (persona-server on free ports, as the Python tests start it)

FIXTURE_WAV = os.path.join(REPO, "..", "shared", "fixtures", "beat2", "2_scott_0_1_1.wav")
RATE = 16000
LAG_METRIC = "persona_audio_to_frame_lag_seconds"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def read_wav(path):
    """Mono int16 samples of a PCM16 or float32 WAV (the wave module reads only the former)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] != b"RIFF" or data[8:12] != b"WAVE":
        raise SystemExit(f"{path}: not a WAV file")
    position, fmt, samples = 12, None, None
    while position + 8 <= len(data):
        chunk, size = data[position:position + 4], int.from_bytes(data[position + 4:position + 8], "little")
        body = data[position + 8:position + 8 + size]
        if chunk == b"fmt ":
            fmt = (int.from_bytes(body[0:2], "little"), int.from_bytes(body[2:4], "little"),
                   int.from_bytes(body[4:8], "little"), int.from_bytes(body[14:16], "little"))
        elif chunk == b"data":
            samples = body
        position += 8 + size + (size & 1)
    if fmt is None or samples is None:
        raise SystemExit(f"{path}: no fmt or data chunk")
    tag, channels, rate, bits = fmt
    if rate != RATE:
        raise SystemExit(f"{path}: {rate} Hz; need {RATE}")
    if tag == 1 and bits == 16:
        values = np.frombuffer(samples, "<i2").astype(np.float32) / 32768
    elif tag == 3 and bits == 32:
        values = np.frombuffer(samples, "<f4")
    else:
        raise SystemExit(f"{path}: format {tag} with {bits} bits; need PCM16 or float32")
    mono = values[:len(values) // channels * channels].reshape(-1, channels).mean(axis=1)
    return (np.clip(mono, -1, 1) * 32767).astype("<i2")


def source_samples(path):
    """Mono int16 samples at 16 kHz of `path`, or a synthetic 3 Hz-syllable tone."""
    if path and os.path.exists(path):
        return read_wav(path)
    t = np.arange(20 * RATE) / RATE
    envelope = np.maximum(0, np.sin(2 * np.pi * 3 * t)) ** 2 * (0.6 + 0.4 * np.sin(2 * np.pi * 0.2 * t))
    return (6000 * envelope * np.sin(2 * np.pi * 150 * t)).astype("<i2")


def write_wav(path, source, seconds):
    count = int(seconds * RATE)
    samples = np.tile(source, count // len(source) + 1)[:count]
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(RATE)
        w.writeframes(samples.tobytes())
    return count


def expected_frames(samples):
    return round(30 * samples / RATE)


def process_status(pid):
    fields = {}
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            key, _, value = line.partition(":")
            fields[key] = value.strip()
    return int(fields["VmRSS"].split()[0]) / 1024.0, int(fields["Threads"])


def lag_buckets(metrics_port):
    """Cumulative live-traffic lag histogram, all profiles summed: [(upper bound, count)]."""
    text = urllib.request.urlopen(f"http://127.0.0.1:{metrics_port}/metrics", timeout=10).read().decode()
    buckets = {}
    for le, value in re.findall(rf'^{LAG_METRIC}_bucket{{(?=[^}}]*traffic="live")[^}}]*le="([^"]+)"[^}}]*}} (\S+)$',
                                text, re.MULTILINE):
        bound = math.inf if le == "+Inf" else float(le)
        buckets[bound] = buckets.get(bound, 0.0) + float(value)
    return sorted(buckets.items())


def quantile(buckets, q):
    """Prometheus' histogram_quantile over cumulative (bound, count) pairs."""
    total = buckets[-1][1] if buckets else 0
    if total <= 0:
        return None
    rank, lower, below = q * total, 0.0, 0.0
    for bound, count in buckets:
        if count >= rank:
            if math.isinf(bound):
                return lower
            return lower + (bound - lower) * (rank - below) / max(count - below, 1e-12)
        lower, below = bound, count
    return lower


CHILDREN = []  # Every client process started, for cleanup.


def refused_at_open(error):
    """Admission refused the stream as it opened: not a failure, it never ran.
    Any other error is one (a mid-stream RESOURCE_EXHAUSTED too)."""
    return bool(re.search(r"RESOURCE_EXHAUSTED: (no capacity for another|session limit)", error or ""))


class ClientRun:
    """One persona-client stream process and what it reported."""

    def __init__(self, kind, bin_dir, target, wav, samples, out_dir, index, extra=()):
        self.kind, self.samples = kind, samples
        self.out = os.path.join(out_dir, f"{kind}_{index}.npz")
        self.process = subprocess.Popen(
            [os.path.join(bin_dir, "persona-client"), "stream", f"--server={target}", f"--audio={wav}",
             "--chunk_ms=20", "--json", f"--out={self.out}", *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        CHILDREN.append(self.process)
        self.result = None

    def finish(self, timeout=None):
        stdout, stderr = self.process.communicate(timeout=timeout)
        lines = [l for l in stdout.splitlines() if l.startswith("{")]
        self.result = json.loads(lines[-1]) if lines else {"error": stderr.strip()[-300:]}
        self.result["exit_code"] = self.process.returncode
        self.result["refused"] = refused_at_open(self.result.get("error"))
        if os.path.exists(self.out):
            os.remove(self.out)
        return self.result


def one_byte_client(build_dir, target, source, results):
    """1 s of PCM16 in 1-byte messages; records (frames received, frames expected, error)."""
    sys.path.insert(0, os.path.join(build_dir, "python"))
    import grpc  # Debian python3-grpcio
    from persona.v1 import gesture_service_pb2 as pb
    from persona.v1 import gesture_service_pb2_grpc as rpc

    audio = np.tile(source, 2)[:RATE].tobytes()

    def requests():
        yield pb.StreamGesturesRequest(config=pb.SessionConfig(
            audio=pb.AudioFormat(sample_rate_hz=RATE, encoding=pb.AUDIO_ENCODING_PCM_S16LE, num_channels=1)))
        for i in range(len(audio)):
            yield pb.StreamGesturesRequest(audio=pb.AudioChunk(data=audio[i:i + 1]))
        yield pb.StreamGesturesRequest(end_of_audio=pb.EndOfAudio())

    frames, error = 0, None
    try:
        with grpc.insecure_channel(target) as channel:
            for response in rpc.GestureServiceStub(channel).StreamGestures(requests(), timeout=600):
                if response.WhichOneof("message") == "frames":
                    frames += len(response.frames.frames)
    except grpc.RpcError as failure:
        error = f"{failure.code().name}: {failure.details()}"
    results.append({"frames": frames, "expected": expected_frames(RATE), "error": error})


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bin-dir", required=True)
    parser.add_argument("--sessions", type=int, default=32)
    parser.add_argument("--minutes", type=float, default=10)
    parser.add_argument("--fault_period", type=float, default=30, help="seconds between rounds of faulty clients")
    parser.add_argument("--audio", default="")
    parser.add_argument("--out", default=os.path.join(REPO, "build", "soak"))
    parser.add_argument("--server_flag", action="append", default=[],
                        help="a persona-server flag, e.g. --server_flag=--max_live_busy_share=0 (repeatable)")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="persona-soak-", dir=args.out)
    build_dir = os.path.dirname(os.path.abspath(args.bin_dir))

    source = source_samples(args.audio or FIXTURE_WAV)
    duration = args.minutes * 60
    long_wav, short_wav = os.path.join(work, "long.wav"), os.path.join(work, "short.wav")
    long_samples = write_wav(long_wav, source, duration)
    short_samples = write_wav(short_wav, source, 20)

    metrics_port = free_port()
    server = Server(args.bin_dir, [f"--metrics_port={metrics_port}", *args.server_flag])
    try:
        start = time.monotonic()
        samples = [{"t": 0.0, "rss_mb": process_status(server.process.pid)[0],
                    "threads": process_status(server.process.pid)[1]}]
        print(f"soak: server on {server.target}; {args.sessions} healthy sessions for {args.minutes} min", flush=True)

        healthy = []
        for i in range(args.sessions):
            healthy.append(ClientRun("healthy", args.bin_dir, server.target, long_wav, long_samples, work, i))
            time.sleep(min(0.3, 10.0 / max(args.sessions, 1)))  # Staggered, as real meetings start.

        faulty, one_byte, stop = [], [], threading.Event()

        def faults():
            index = 0
            while not stop.wait(args.fault_period if index else 5):
                if time.monotonic() - start > duration - 30:
                    return
                runs = {kind: ClientRun(kind, args.bin_dir, server.target, short_wav, short_samples, work, index, extra)
                        for kind, extra in (("vanish", ()), ("stopped", ()), ("fast", ("--as_fast_as_possible",)))}
                threading.Thread(target=one_byte_client, args=(build_dir, server.target, source, one_byte),
                                 daemon=True).start()
                faulty.extend(runs.values())

                def misbehave(runs=runs):
                    time.sleep(3)
                    runs["stopped"].process.send_signal(signal.SIGSTOP)
                    time.sleep(2)
                    runs["vanish"].process.kill()
                    time.sleep(68)
                    runs["stopped"].process.kill()
                    runs["stopped"].process.send_signal(signal.SIGCONT)

                threading.Thread(target=misbehave, daemon=True).start()
                index += 1

        fault_thread = threading.Thread(target=faults, daemon=True)
        fault_thread.start()

        lags, previous = [], lag_buckets(metrics_port)
        next_sample, next_lag = 10.0, 60.0
        while any(run.process.poll() is None for run in healthy):
            time.sleep(1)
            now = time.monotonic() - start
            if now >= next_sample:
                rss, threads = process_status(server.process.pid)
                samples.append({"t": round(now, 1), "rss_mb": rss, "threads": threads})
                next_sample += 10
            if now >= next_lag:
                current = lag_buckets(metrics_port)
                delta = [(b, c - p) for (b, c), (_, p) in zip(current, previous)] if previous else current
                lags.append({"minute": round(now / 60, 1), "frames": delta[-1][1] if delta else 0,
                             **{f"p{int(q * 100)}": quantile(delta, q) for q in (0.5, 0.95, 0.99)}})
                previous = current
                print(f"soak: {lags[-1]} rss {samples[-1]['rss_mb']:.0f} MB threads {samples[-1]['threads']}",
                      flush=True)
                next_lag += 60
        under_load = samples[-1]  # The last sample with the healthy sessions running.
        stop.set()
        fault_thread.join()
        results = {"healthy": [run.finish() for run in healthy]}
        for run in faulty:
            try:
                results.setdefault(run.kind, []).append(run.finish(timeout=180))
            except subprocess.TimeoutExpired:
                run.process.kill()
                results.setdefault(run.kind, []).append({"error": "no end after 180 s", "exit_code": None})
        deadline = time.monotonic() + 300
        while len(one_byte) < len([run for run in faulty if run.kind == "fast"]) and time.monotonic() < deadline:
            time.sleep(1)
        rss, threads = process_status(server.process.pid)
        samples.append({"t": round(time.monotonic() - start, 1), "rss_mb": rss, "threads": threads})
        page = urllib.request.urlopen(f"http://127.0.0.1:{metrics_port}/metrics", timeout=10).read().decode()
        counters = {f"{name}{{{labels}}}": float(value) for name, labels, value in re.findall(
            r"^(persona_sessions_total|persona_rpc_errors_total)\{([^}]*)\} (\S+)$", page, re.MULTILINE)
            if float(value) > 0}
    finally:
        for process in CHILDREN:  # Whatever an error left running, frozen ones too.
            if process.poll() is None:
                process.send_signal(signal.SIGCONT)
                process.kill()
                process.wait()
        if server.process.poll() is None:
            server.stop()

    admitted = {kind: [r for r in runs if not r.get("refused")] for kind, runs in results.items()}
    lost = sum(max(0, expected_frames(long_samples) - r.get("frames", 0)) for r in admitted["healthy"])
    lost += sum(max(0, expected_frames(short_samples) - r.get("frames", 0)) for r in admitted.get("fast", []))
    one_byte_admitted = [r for r in one_byte if not refused_at_open(r["error"])]
    lost += sum(max(0, r["expected"] - r["frames"]) for r in one_byte_admitted)
    after_minute = next(s for s in samples if s["t"] >= 60) if any(s["t"] >= 60 for s in samples) else samples[-1]
    rss_change = under_load["rss_mb"] / after_minute["rss_mb"] - 1
    failed = [r for kind in ("healthy", "fast") for r in admitted.get(kind, []) if r.get("exit_code") != 0]

    def lags_of(q):
        return [r[f"lag_{q}_seconds"] for r in admitted["healthy"] if f"lag_{q}_seconds" in r]

    failed += [r for r in one_byte_admitted if r["error"]]
    # One 1-byte client per round; one that never finished is a failure too.
    one_byte_started = len([run for run in faulty if run.kind == "fast"])
    failed += [{"error": "1-byte client did not finish"}] * max(0, one_byte_started - len(one_byte))
    report = {
        "sessions": args.sessions, "minutes": args.minutes, "server_flags": args.server_flag, "frames_lost": lost,
        "refused_at_open": {kind: len(runs) - len(admitted[kind]) for kind, runs in results.items()},
        "frames_expected_per_healthy_session": expected_frames(long_samples),
        "rss_mb": {"start": samples[0]["rss_mb"], "after_1_min": after_minute["rss_mb"],
                   "end_under_load": under_load["rss_mb"], "after_all_clients": samples[-1]["rss_mb"],
                   "max": max(s["rss_mb"] for s in samples), "change_after_1_min": rss_change},
        "threads": {"start": samples[0]["threads"], "max": max(s["threads"] for s in samples),
                    "end": samples[-1]["threads"]},
        "lag_by_minute": lags,
        "healthy_client_lag_median": {q: float(np.median(lags_of(q))) if lags_of(q) else None
                                      for q in ("p50", "p95", "p99")},
        "faulty": {kind: {"runs": len(runs), "exit_codes": sorted({str(r.get("exit_code")) for r in runs}),
                          "errors": sorted({r.get("error", "")[:120] for r in runs if r.get("error")})[:5]}
                   for kind, runs in results.items() if kind != "healthy"},
        "one_byte": {"runs": one_byte_started, "finished": len(one_byte),
                     "refused_at_open": len(one_byte) - len(one_byte_admitted),
                     "frames": [r["frames"] for r in one_byte][:10],
                     "errors": sorted({r["error"] for r in one_byte if r["error"]})[:5]},
        "failed_clients": len(failed),
        "server_counters": counters,
        "samples": samples,
    }
    with open(os.path.join(args.out, "soak.json"), "w") as out:
        json.dump(report, out, indent=1)
    print(json.dumps({k: v for k, v in report.items() if k != "samples"}, indent=1))
    ok = lost == 0 and not failed and abs(rss_change) <= 0.05
    print(f"soak: {'PASS' if ok else 'FAIL'}: {lost} frames lost, {len(failed)} failed clients, "
          f"RSS {rss_change:+.1%} from minute 1 to the end", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
