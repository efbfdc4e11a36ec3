"""Python client of PersonaGest Serve (persona.v1.GestureService).

    from persona_client import Client
    with Client("localhost:50051") as client:
        result = client.stream_file("talk.wav", speaker_id="2")
        result.save_npz("talk.npz")

The gRPC stubs (persona/v1/gesture_service_pb2*.py) are generated from
proto/ when the project builds, into build/python beside a copy of this
package: put build/python on PYTHONPATH. Needs grpcio, protobuf and numpy
(Debian: python3-grpcio, python3-protobuf, python3-numpy).
"""

from persona_client.client import (  # noqa: F401
    Client,
    GestureError,
    Motion,
    StreamSummary,
    read_wav,
)

__all__ = ["Client", "GestureError", "Motion", "StreamSummary", "read_wav"]
