"""A raw HTTP/2 client that stops reading, against a real persona-server.

    PYTHONPATH=build/python python3 tests/server/raw_http2_test.py --bin-dir build/bin

It opens StreamGestures with a 1 KiB stream window, sends a config, 10 s of
audio and end of audio, and never grants the server more window. The server
must cancel the stream after --stalled_reader_timeout_seconds and the client
must still read why: trailers with DEADLINE_EXCEEDED naming the flag
(trailers are not flow-controlled; docs/api.md). Exits 77 (skipped) where
python3-h2 is missing; CI installs it (scripts/packages/test.txt).
"""

import math
import os
import socket
import struct
import sys
import time
import unittest

try:
    import h2.config
    import h2.connection
    import h2.events
    import h2.settings
    from persona.v1 import gesture_service_pb2 as pb
except ImportError as missing:  # Debian: python3-h2, python3-protobuf
    print(f"skipped: {missing}", file=sys.stderr)
    sys.exit(77)

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "testing"))
from persona_server import Server, test_main  # noqa: E402  (tests/testing/persona_server.py)

BIN_DIR = None
STALL_SECONDS = 2
WINDOW_BYTES = 1024


def grpc_message(request):
    body = request.SerializeToString()
    return b"\x00" + struct.pack(">I", len(body)) + body


def stream_payload(seconds):
    config = pb.SessionConfig(audio=pb.AudioFormat(sample_rate_hz=16000, encoding=pb.AUDIO_ENCODING_PCM_S16LE,
                                                   num_channels=1))
    payload = grpc_message(pb.StreamGesturesRequest(config=config))
    pcm = b"".join(struct.pack("<h", int(8000 * math.sin(2 * math.pi * 220 * i / 16000)))
                   for i in range(int(16000 * seconds)))
    for offset in range(0, len(pcm), 32000):
        payload += grpc_message(pb.StreamGesturesRequest(audio=pb.AudioChunk(data=pcm[offset:offset + 32000])))
    return payload + grpc_message(pb.StreamGesturesRequest(end_of_audio=pb.EndOfAudio()))


class StoppedReaderTest(unittest.TestCase):
    def test_a_client_whose_window_stays_closed_reads_deadline_exceeded(self):
        server = Server(BIN_DIR, [f"--stalled_reader_timeout_seconds={STALL_SECONDS}"])
        try:
            sock = socket.create_connection(("127.0.0.1", server.port))
            conn = h2.connection.H2Connection(h2.config.H2Configuration(client_side=True))
            conn.initiate_connection()
            conn.update_settings({h2.settings.SettingCodes.INITIAL_WINDOW_SIZE: WINDOW_BYTES})
            stream = conn.get_next_available_stream_id()
            conn.send_headers(stream, [(":method", "POST"), (":scheme", "http"),
                                       (":path", "/persona.v1.GestureService/StreamGestures"),
                                       (":authority", "localhost"), ("content-type", "application/grpc"),
                                       ("te", "trailers")])
            sock.sendall(conn.data_to_send())
            payload, sent, data_bytes, trailers, reset = stream_payload(10), 0, 0, None, None
            started = time.monotonic()
            sock.settimeout(0.2)
            while trailers is None and reset is None and time.monotonic() - started < STALL_SECONDS + 30:
                # Send what the server's window allows; never acknowledge what it sends.
                while sent < len(payload):
                    room = min(conn.local_flow_control_window(stream), conn.max_outbound_frame_size,
                               len(payload) - sent)
                    if room <= 0:
                        break
                    conn.send_data(stream, payload[sent:sent + room], end_stream=sent + room == len(payload))
                    sent += room
                sock.sendall(conn.data_to_send())
                try:
                    data = sock.recv(65536)
                except socket.timeout:
                    continue
                if not data:
                    break
                for event in conn.receive_data(data):
                    if isinstance(event, h2.events.DataReceived):
                        data_bytes += len(event.data)
                    elif isinstance(event, h2.events.TrailersReceived):
                        trailers = {k.decode(): v.decode() for k, v in event.headers}
                    elif isinstance(event, h2.events.StreamReset):
                        reset = event.error_code
                sock.sendall(conn.data_to_send())
            elapsed = time.monotonic() - started
            sock.close()
            self.assertIsNone(reset, "the stream was reset instead of finished")
            self.assertIsNotNone(trailers, "no trailers: " + "".join(server.lines[-10:]))
            self.assertEqual(trailers.get("grpc-status"), "4", trailers)  # DEADLINE_EXCEEDED
            self.assertIn("stalled_reader_timeout_seconds", trailers.get("grpc-message", ""))
            self.assertLessEqual(data_bytes, WINDOW_BYTES, "the server sent past the window")
            self.assertGreaterEqual(elapsed, STALL_SECONDS, "cancelled before the client stalled that long")
        finally:
            server.stop()


def set_bin_dir(bin_dir):
    global BIN_DIR
    BIN_DIR = bin_dir


if __name__ == "__main__":
    sys.exit(test_main(on_start=set_bin_dir))
