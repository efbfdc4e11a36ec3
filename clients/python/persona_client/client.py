"""The PersonaGest Serve client: streaming, batch generation, health, model info.

A Client owns one gRPC channel; its methods may be called from several
threads at once (grpc channels are thread-safe), each call blocking until its
RPC ends. docs/api.md describes the RPCs and their errors.
"""

import dataclasses
import io
import os
import threading
import time
import wave

import grpc
import numpy as np

from persona.v1 import gesture_service_pb2 as pb
from persona.v1 import gesture_service_pb2_grpc as pb_grpc

_UPLOAD_CHUNK_BYTES = 512 << 10
_PROFILES = {"quality": pb.PROFILE_QUALITY, "low_latency": pb.PROFILE_LOW_LATENCY, "live": pb.PROFILE_LIVE}
_PARTS = {"upper": pb.BODY_PART_UPPER, "hands": pb.BODY_PART_HANDS, "lower": pb.BODY_PART_LOWER}
_PART_NAMES = {value: name for name, value in _PARTS.items()}
_HEALTH_STATUS = {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}


class GestureError(Exception):
    """An RPC that failed: `code` is the grpc.StatusCode, `message` the server's words."""

    def __init__(self, code, message):
        super().__init__(f"{code.name}: {message}")
        self.code = code
        self.message = message


@dataclasses.dataclass
class StreamSummary:
    """What the server reports when a stream or a generation ends."""

    frames: int
    audio_seconds: float
    compute_seconds: float
    first_frame_latency_seconds: float
    # (speaker_id, name, weight) of the known speakers a style reference resembled.
    style_speakers: list


@dataclasses.dataclass
class Motion:
    """SMPL-X motion at `frame_rate_hz`, laid out as a BEAT2 npz.

    poses: (T, 165) float32 axis-angle, radians, 55 joints in SMPL-X order;
    expressions: (T, 100) float32 FLAME coefficients; trans: (T, 3) float64
    root translation in metres, y up; betas: (300,) float32 body shape.
    """

    poses: np.ndarray
    expressions: np.ndarray
    trans: np.ndarray
    betas: np.ndarray
    frame_rate_hz: float = 30.0
    session_id: str = ""
    style_parts: list = dataclasses.field(default_factory=list)
    summary: StreamSummary = None
    reconnects: int = 0  # Dropped connections the stream resumed after.

    @property
    def num_frames(self):
        return len(self.poses)

    def save_npz(self, path):
        """Writes BEAT2's keys and dtypes, as persona-client does."""
        np.savez(path, poses=self.poses.astype(np.float32), expressions=self.expressions.astype(np.float64),
                 trans=self.trans.astype(np.float64), betas=self.betas.astype(np.float32),
                 model=np.array("smplx2020"), gender=np.array("neutral"),
                 mocap_frame_rate=np.array(int(round(self.frame_rate_hz)), np.int32))

    @classmethod
    def from_npz_bytes(cls, data):
        with np.load(io.BytesIO(data)) as npz:
            return cls(poses=npz["poses"].astype(np.float32), expressions=npz["expressions"].astype(np.float32),
                       trans=npz["trans"].astype(np.float64), betas=npz["betas"].astype(np.float32),
                       frame_rate_hz=float(npz["mocap_frame_rate"]))


def read_wav(path):
    """(samples, sample_rate_hz) of a PCM WAV file: float32 in [-1, 1], shape (frames, channels)."""
    with wave.open(os.fspath(path), "rb") as wav:
        width, channels, rate = wav.getsampwidth(), wav.getnchannels(), wav.getframerate()
        data = wav.readframes(wav.getnframes())
    if width == 2:
        samples = np.frombuffer(data, "<i2").astype(np.float32) / 32768.0
    elif width == 4:
        samples = np.frombuffer(data, "<i4").astype(np.float32) / 2147483648.0
    elif width == 1:
        samples = (np.frombuffer(data, np.uint8).astype(np.float32) - 128.0) / 128.0
    else:
        raise ValueError(f"{path}: {8 * width}-bit WAV is not supported (8, 16 or 32-bit PCM)")
    return samples.reshape(-1, channels), rate


def _style_reference(style):
    """A StyleReference from a path (.npz BEAT2 or .bvh) or a StyleReference."""
    if isinstance(style, pb.StyleReference):
        return style
    path = os.fspath(style)
    with open(path, "rb") as f:
        data = f.read()
    extension = os.path.splitext(path)[1].lower()
    if extension == ".npz":
        return pb.StyleReference(beat2_npz=data)
    if extension == ".bvh":
        return pb.StyleReference(bvh=data)
    raise ValueError(f"{path}: a style reference is a BEAT2 .npz or a .bvh file")


def _options(speaker_id, style, part_styles, profile, seed):
    if profile not in _PROFILES:
        raise ValueError(f"unknown profile {profile!r} (quality, low_latency or live)")
    options = pb.GenerationOptions(speaker_id=speaker_id, profile=_PROFILES[profile], seed=seed)
    if style is not None:
        options.style.CopyFrom(_style_reference(style))
    for part, reference in (part_styles or {}).items():
        if part not in _PARTS:
            raise ValueError(f"unknown part {part!r} (upper, hands or lower)")
        options.part_styles.add(part=_PARTS[part], style=_style_reference(reference))
    return options


def _summary(message):
    return StreamSummary(frames=message.frames, audio_seconds=message.audio_seconds,
                         compute_seconds=message.compute_seconds,
                         first_frame_latency_seconds=message.first_frame_latency_seconds,
                         style_speakers=[(s.speaker_id, s.name, s.weight) for s in message.style_speakers])


class _MotionBuilder:
    """Collects SessionStarted and MotionFrames messages into a Motion."""

    def __init__(self):
        self.poses, self.expressions, self.trans = [], [], []
        self.started = None

    def start(self, started):
        if started.layout.values_per_joint not in (0, 3):
            raise GestureError(grpc.StatusCode.DATA_LOSS, "the client asks for axis-angle frames")
        self.started = started

    def add(self, frame):
        if frame.index != len(self.poses):
            raise GestureError(grpc.StatusCode.DATA_LOSS, f"frame {frame.index} arrived, expected {len(self.poses)}")
        pose = np.zeros(165, np.float32)
        pose[0:3] = frame.global_orient
        pose[3:66] = frame.body_pose
        if frame.jaw_pose:
            pose[66:69] = frame.jaw_pose
            pose[69:75] = frame.eye_pose
        pose[75:165] = frame.hand_pose
        expressions = np.zeros(100, np.float32)
        expressions[:len(frame.expressions)] = frame.expressions
        self.poses.append(pose)
        self.expressions.append(expressions)
        self.trans.append(np.array(frame.transl, np.float64))

    def motion(self, summary, reconnects=0):
        started = self.started or pb.SessionStarted(frame_rate_hz=30)
        betas = np.zeros(300, np.float32)
        betas[:len(started.betas)] = started.betas
        return Motion(poses=np.array(self.poses, np.float32).reshape(-1, 165),
                      expressions=np.array(self.expressions, np.float32).reshape(-1, 100),
                      trans=np.array(self.trans, np.float64).reshape(-1, 3), betas=betas,
                      frame_rate_hz=started.frame_rate_hz, session_id=started.session_id,
                      style_parts=[_PART_NAMES.get(p, "face") for p in started.style_parts],
                      summary=_summary(summary) if summary is not None else None, reconnects=reconnects)


class Client:
    """A connection to persona-server. Thread-safe; close() (or `with`) releases it."""

    def __init__(self, target="localhost:50051", *, credentials=None, timeout_seconds=10.0):
        """credentials: grpc.ssl_channel_credentials(...) for TLS, None for plaintext.
        timeout_seconds: the deadline of unary calls (health, model_info)."""
        self._channel = grpc.secure_channel(target, credentials) if credentials else grpc.insecure_channel(target)
        self._stub = pb_grpc.GestureServiceStub(self._channel)
        self._timeout_seconds = timeout_seconds
        # grpc.health.v1.Health/Check by hand: its two one-field messages are
        # encoded here, so no health stub (whose Python package would be
        # named `grpc`, like grpcio's own) has to be generated.
        self._health_check = self._channel.unary_unary("/grpc.health.v1.Health/Check",
                                                       request_serializer=_encode_health_request,
                                                       response_deserializer=_decode_health_status)

    def close(self):
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def health(self, service=""):
        """"SERVING", "NOT_SERVING", ...: "" is liveness, "persona.v1.GestureService" readiness."""
        try:
            return self._health_check(service, timeout=self._timeout_seconds)
        except grpc.RpcError as error:
            raise GestureError(error.code(), error.details()) from None

    def model_info(self):
        """The ModelInfo message: model, speakers, profiles, limits."""
        try:
            return self._stub.GetModelInfo(pb.GetModelInfoRequest(), timeout=self._timeout_seconds)
        except grpc.RpcError as error:
            raise GestureError(error.code(), error.details()) from None

    def stream(self, samples, sample_rate_hz, *, speaker_id="", style=None, part_styles=None, profile="quality",
               seed=0, chunk_ms=100, real_time=True, on_frames=None, timeout_seconds=None, max_reconnects=3,
               drop_after_frames=0):
        """Streams audio over StreamGestures and returns the Motion.

        samples: float array in [-1, 1], shape (frames,) or (frames, channels).
        style: a path to a BEAT2 .npz or .bvh reference (or a StyleReference);
        part_styles: {"upper"|"hands"|"lower": path} for part-wise mixing.
        real_time: send the audio at its own pace, as a live client would;
        False sends it as fast as the server takes it.
        on_frames: called with each list of MotionFrame messages as it arrives.
        max_reconnects: when the connection drops (UNAVAILABLE), resume the
        session from the server's latest ResumePoint this many times: the
        frames continue without a gap or a repeat (docs/api.md, "Resuming a
        stream"). drop_after_frames: fault injection, cuts the first
        connection once that many frames arrived (0: off).
        """
        samples = np.asarray(samples, np.float32)
        if samples.ndim == 1:
            samples = samples[:, None]
        if samples.ndim != 2 or samples.shape[1] < 1:
            raise ValueError("samples must have shape (frames,) or (frames, channels)")
        chunk_frames = max(1, int(sample_rate_hz * chunk_ms / 1000))
        config = pb.SessionConfig(
            audio=pb.AudioFormat(sample_rate_hz=int(sample_rate_hz), encoding=pb.AUDIO_ENCODING_PCM_F32LE,
                                 num_channels=samples.shape[1]),
            options=_options(speaker_id, style, part_styles, profile, seed))
        start = time.monotonic()

        def requests(message, first_frame, stop):
            yield pb.StreamGesturesRequest(config=message)
            for begin in range(first_frame, len(samples), chunk_frames):
                if stop.is_set():
                    return
                if real_time:
                    # Audio sent again after a drop has happened already: at once.
                    delay = start + begin / sample_rate_hz - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                chunk = samples[begin:begin + chunk_frames]
                yield pb.StreamGesturesRequest(audio=pb.AudioChunk(data=chunk.astype("<f4").tobytes()))
            yield pb.StreamGesturesRequest(end_of_audio=pb.EndOfAudio())

        duration = len(samples) / sample_rate_hz
        timeout = timeout_seconds if timeout_seconds is not None else 60.0 + 3.0 * duration
        builder, summary, resume_point, reconnects = _MotionBuilder(), None, None, 0
        while True:
            message, first_frame = config, 0
            if reconnects > 0:
                message = pb.SessionConfig()
                message.CopyFrom(config)
                message.resume.token = resume_point.token
                message.resume.next_frame_index = len(builder.poses)
                first_frame = resume_point.audio_sample
            stop = threading.Event()
            call = self._stub.StreamGestures(requests(message, first_frame, stop), timeout=timeout)
            cut = False
            try:
                for response in call:
                    kind = response.WhichOneof("message")
                    if kind == "started":
                        if reconnects == 0:
                            builder.start(response.started)
                    elif kind == "frames":
                        for frame in response.frames.frames:
                            builder.add(frame)
                        if on_frames is not None:
                            on_frames(list(response.frames.frames))
                        if (reconnects == 0 and drop_after_frames > 0 and not cut and resume_point is not None
                                and len(builder.poses) >= drop_after_frames):
                            cut = True
                            call.cancel()
                    elif kind == "resume":
                        resume_point = response.resume
                    elif kind == "summary":
                        summary = response.summary
                return builder.motion(summary, reconnects)
            except grpc.RpcError as error:
                code = error.code()
                lost = (code == grpc.StatusCode.UNAVAILABLE or (cut and code == grpc.StatusCode.CANCELLED)
                        or (reconnects > 0 and code == grpc.StatusCode.RESOURCE_EXHAUSTED))
                if not lost or resume_point is None or reconnects >= max_reconnects:
                    raise GestureError(code, error.details()) from None
                reconnects += 1
                time.sleep(0.1 * 2 ** min(reconnects - 1, 4))
            finally:
                stop.set()

    def stream_file(self, path, **kwargs):
        """stream() of a PCM WAV file's samples at its own rate."""
        samples, rate = read_wav(path)
        return self.stream(samples, rate, **kwargs)

    def generate(self, audio, *, file_name="", speaker_id="", style=None, part_styles=None, profile="quality",
                 seed=0, timeout_seconds=1800.0):
        """Generates the Motion of a whole audio file in one Generate call.

        audio: a path to any file the server decodes (WAV, FLAC, Ogg, MP3...) or its bytes.
        """
        if isinstance(audio, (bytes, bytearray)):
            data = bytes(audio)
        else:
            with open(os.fspath(audio), "rb") as f:
                data = f.read()
            file_name = file_name or os.path.basename(os.fspath(audio))
        config = pb.GenerateConfig(options=_options(speaker_id, style, part_styles, profile, seed),
                                   result_format=pb.RESULT_FORMAT_BEAT2_NPZ, file_name=file_name)

        def requests():
            yield pb.GenerateRequest(config=config)
            for offset in range(0, len(data), _UPLOAD_CHUNK_BYTES):
                yield pb.GenerateRequest(file_chunk=data[offset:offset + _UPLOAD_CHUNK_BYTES])

        chunks, started, summary = [], None, None
        try:
            for response in self._stub.Generate(requests(), timeout=timeout_seconds):
                kind = response.WhichOneof("message")
                if kind == "npz_chunk":
                    chunks.append(response.npz_chunk)
                elif kind == "started":
                    started = response.started
                elif kind == "summary":
                    summary = response.summary
        except grpc.RpcError as error:
            raise GestureError(error.code(), error.details()) from None
        motion = Motion.from_npz_bytes(b"".join(chunks))
        if started is not None:
            motion.session_id = started.session_id
            motion.style_parts = [_PART_NAMES.get(p, "face") for p in started.style_parts]
        motion.summary = _summary(summary) if summary is not None else None
        return motion


def _encode_health_request(service):
    encoded = service.encode("utf-8")
    if not encoded:
        return b""
    if len(encoded) > 127:
        raise ValueError("service name too long")
    return b"\x0a" + bytes([len(encoded)]) + encoded  # field 1, length-delimited


def _decode_health_status(data):
    # HealthCheckResponse has one field, `status` (1, varint); absent = UNKNOWN.
    status, i = 0, 0
    while i < len(data):
        key = data[i]
        i += 1
        if key != 0x08:
            break
        status, shift = 0, 0
        while i < len(data):
            byte = data[i]
            i += 1
            status |= (byte & 0x7F) << shift
            shift += 7
            if not byte & 0x80:
                break
    return _HEALTH_STATUS.get(status, f"UNKNOWN({status})")
