"""The Python client (clients/python) against a real persona-server.

    PYTHONPATH=build/python python3 tests/clients/python/test_python_client.py --bin-dir build/bin

Starts persona-server (its embedded default model) on free ports, then
streams, generates, checks health and model info through persona_client,
and describes the health service through server reflection alone, as
grpcurl does without a .proto. Exits 77 (skipped) where grpcio is missing.
"""

import io
import math
import os
import subprocess
import sys
import tempfile
import unittest
import wave

try:
    import grpc
    import numpy as np
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
except ImportError as missing:  # Debian: python3-grpcio, python3-protobuf, python3-numpy
    print(f"skipped: {missing}", file=sys.stderr)
    sys.exit(77)

from persona_client import Client, GestureError, read_wav

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "testing"))
from persona_server import Server, test_main  # noqa: E402  (tests/testing/persona_server.py)

BIN_DIR = None
SERVER = None


def speechlike(seconds, rate=16000):
    """A 190 Hz tone with a 3 Hz syllable envelope."""
    t = np.arange(int(seconds * rate)) / rate
    return (0.25 * (0.5 + 0.5 * np.sin(2 * np.pi * 3 * t)) * np.sin(2 * np.pi * 190 * t)).astype(np.float32)


def wav_bytes(samples, rate=16000):
    buffer = io.BytesIO()
    with wave.open(buffer, "wb") as wav:
        wav.setnchannels(1)
        wav.setsampwidth(2)
        wav.setframerate(rate)
        wav.writeframes((np.clip(samples, -1, 1) * 32767).astype("<i2").tobytes())
    return buffer.getvalue()


# ---- A minimal protobuf wire codec, for the reflection test only.
def varint(value):
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def string_field(number, text):
    data = text.encode()
    return varint(number << 3 | 2) + varint(len(data)) + data


def read_varint(data, i):
    """(value, next index) of the varint at data[i]."""
    value, shift = 0, 0
    while True:
        byte = data[i]
        i += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            return value, i


def fields(data):
    """[(field number, value)] of a message: ints for varints, bytes for length-delimited."""
    out, i = [], 0
    while i < len(data):
        key, i = read_varint(data, i)
        number, wire_type = key >> 3, key & 7
        if wire_type == 0:
            value, i = read_varint(data, i)
        elif wire_type == 2:
            length, i = read_varint(data, i)
            value = data[i:i + length]
            i += length
        else:
            raise ValueError(f"wire type {wire_type} not expected here")
        out.append((number, value))
    return out


class PythonClientTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.client = Client(SERVER.target, timeout_seconds=30)
        cls.dir = tempfile.mkdtemp(prefix="persona_python_client_")

    @classmethod
    def tearDownClass(cls):
        cls.client.close()

    def test_health_and_model_info(self):
        self.assertEqual(self.client.health(), "SERVING")
        self.assertEqual(self.client.health("persona.v1.GestureService"), "SERVING")
        with self.assertRaises(GestureError) as raised:
            self.client.health("no.such.Service")
        self.assertEqual(raised.exception.code, grpc.StatusCode.NOT_FOUND)
        info = self.client.model_info()
        self.assertIn("scott", [speaker.name for speaker in info.speakers])
        self.assertIn("quality", [profile.name for profile in info.profiles])

    def test_stream_returns_one_frame_per_thirtieth_of_a_second_and_a_seed_reproduces_it(self):
        arrived = []
        motion = self.client.stream(speechlike(3.0), 16000, real_time=False, seed=4,
                                    on_frames=lambda frames: arrived.extend(f.index for f in frames))
        self.assertEqual(motion.num_frames, 90)
        self.assertEqual(arrived, list(range(90)))
        self.assertEqual(motion.poses.shape, (90, 165))
        self.assertEqual(motion.expressions.shape, (90, 100))
        self.assertEqual(motion.trans.shape, (90, 3))
        self.assertTrue(np.isfinite(motion.poses).all())
        self.assertGreater(float(np.abs(np.diff(motion.poses, axis=0)).sum()), 0.0, "the avatar moves")
        self.assertEqual(motion.summary.frames, 90)
        self.assertAlmostEqual(motion.summary.audio_seconds, 3.0, places=5)
        again = self.client.stream(speechlike(3.0), 16000, real_time=False, seed=4)
        np.testing.assert_array_equal(motion.poses, again.poses)

        path = os.path.join(self.dir, "stream.npz")
        motion.save_npz(path)
        with np.load(path) as npz:
            self.assertEqual(npz["poses"].dtype, np.float32)
            self.assertEqual(npz["trans"].dtype, np.float64)
            self.assertEqual(int(npz["mocap_frame_rate"]), 30)
            np.testing.assert_array_equal(npz["poses"], motion.poses)

    def test_a_cut_connection_resumes_the_same_session_without_a_gap_or_a_repeat(self):
        audio = speechlike(8.0)
        for profile in ("low_latency", "live"):
            with self.subTest(profile=profile):
                whole = self.client.stream(audio, 16000, real_time=False, seed=6, profile=profile)
                arrived = []
                cut = self.client.stream(audio, 16000, real_time=False, seed=6, profile=profile,
                                         drop_after_frames=60,
                                         on_frames=lambda frames: arrived.extend(f.index for f in frames))
                self.assertEqual(cut.reconnects, 1)
                self.assertEqual(arrived, list(range(240)))
                np.testing.assert_allclose(cut.poses, whole.poses, atol=1e-5)
                self.assertEqual(cut.summary.frames, 240)

    def test_stream_file_paces_itself_in_real_time(self):
        path = os.path.join(self.dir, "talk.wav")
        with open(path, "wb") as f:
            f.write(wav_bytes(speechlike(1.0)))
        samples, rate = read_wav(path)
        self.assertEqual((samples.shape, rate), ((16000, 1), 16000))
        motion = self.client.stream_file(path, chunk_ms=50)
        self.assertEqual(motion.num_frames, 30)
        # Real-time pacing: the server received the second of audio over at
        # least about a second, so the first frame came after it began.
        self.assertGreater(motion.summary.first_frame_latency_seconds, 0.0)

    def test_generate_returns_the_whole_file(self):
        motion = self.client.generate(wav_bytes(speechlike(2.0)), file_name="two_seconds.wav", seed=2)
        self.assertEqual(motion.num_frames, 60)
        self.assertEqual(motion.summary.frames, 60)
        self.assertTrue(np.isfinite(motion.poses).all())

    def test_a_style_reference_written_by_persona_client_drives_the_body(self):
        # persona-client's own BVH export, fed back as a style reference.
        wav = os.path.join(self.dir, "ref.wav")
        with open(wav, "wb") as f:
            f.write(wav_bytes(speechlike(3.0)))
        bvh = os.path.join(self.dir, "ref.bvh")
        subprocess.run([os.path.join(BIN_DIR, "persona-client"), "stream", f"--server={SERVER.target}",
                        f"--audio={wav}", f"--out={bvh}", "--as_fast_as_possible"], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        motion = self.client.stream(speechlike(2.0), 16000, real_time=False, style=bvh)
        self.assertEqual(motion.num_frames, 60)
        self.assertIn("upper", motion.style_parts)

    def test_errors_name_what_is_wrong(self):
        with self.assertRaises(GestureError) as raised:
            self.client.stream(speechlike(1.0), 16000, real_time=False, speaker_id="nobody")
        self.assertIn("nobody", raised.exception.message)
        self.assertIn(raised.exception.code, (grpc.StatusCode.INVALID_ARGUMENT, grpc.StatusCode.NOT_FOUND))
        with self.assertRaises(GestureError) as raised:
            self.client.stream(speechlike(1.0), 4000, real_time=False)
        self.assertEqual(raised.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        with self.assertRaises(ValueError):
            self.client.stream(speechlike(1.0), 16000, profile="fastest")
        with self.assertRaises(GestureError) as raised:
            self.client.generate(b"this is not audio", file_name="notes.txt")
        self.assertEqual(raised.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertEqual(self.client.health(), "SERVING", "the server survived")


class ReflectionTest(unittest.TestCase):
    """What grpcurl does: list services and call Health/Check from descriptors the server sends."""

    def reflect(self, channel, request):
        call = channel.stream_stream("/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
                                     request_serializer=lambda b: b, response_deserializer=lambda b: b)
        responses = list(call(iter([request]), timeout=30))
        self.assertEqual(len(responses), 1)
        return dict((number, value) for number, value in fields(responses[0]) if number != 2)

    def test_health_is_described_and_callable_without_a_proto_file(self):
        with grpc.insecure_channel(SERVER.target) as channel:
            listed = self.reflect(channel, string_field(7, "*"))  # list_services
            self.assertIn(6, listed, f"no list_services_response: {listed}")
            services = [dict(fields(service))[1].decode() for _, service in fields(listed[6])]
            self.assertIn("grpc.health.v1.Health", services)
            self.assertIn("persona.v1.GestureService", services)

            described = self.reflect(channel, string_field(4, "grpc.health.v1.Health"))  # file_containing_symbol
            self.assertIn(4, described, f"the server cannot describe grpc.health.v1.Health: {described}")
            pool = descriptor_pool.DescriptorPool()
            files = [descriptor_pb2.FileDescriptorProto.FromString(raw) for _, raw in fields(described[4])]
            for file_proto in files:
                pool.Add(file_proto)
            service = pool.FindServiceByName("grpc.health.v1.Health")
            check = service.FindMethodByName("Check")
            request_class = message_factory.MessageFactory(pool).GetPrototype(check.input_type)
            response_class = message_factory.MessageFactory(pool).GetPrototype(check.output_type)
            call = channel.unary_unary("/grpc.health.v1.Health/Check",
                                       request_serializer=lambda m: m.SerializeToString(),
                                       response_deserializer=response_class.FromString)
            response = call(request_class(service=""), timeout=30)
            status = response.DESCRIPTOR.fields_by_name["status"].enum_type.values_by_number[response.status].name
            self.assertEqual(status, "SERVING")


def start(bin_dir):
    global BIN_DIR, SERVER
    BIN_DIR = bin_dir
    SERVER = Server(bin_dir)


if __name__ == "__main__":
    sys.exit(test_main(on_start=start, on_stop=lambda: SERVER.stop()))
