#!/usr/bin/env python3
"""Streams a WAV file to persona-server as a live client would and saves the motion.

    PYTHONPATH=build/python python3 clients/python/examples/stream_wav.py \
        --server=localhost:50051 --audio=talk.wav --out=talk.npz [--style=ref.bvh] [--fast]

With --generate the whole file goes in one Generate call instead.
"""

import argparse
import sys

from persona_client import Client, GestureError


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--server", default="localhost:50051")
    parser.add_argument("--audio", required=True, help="a PCM WAV file (any file with --generate)")
    parser.add_argument("--out", required=True, help="the BEAT2 npz to write")
    parser.add_argument("--speaker", default="", help="speaker id; the model's default when empty")
    parser.add_argument("--style", help="a style reference: BEAT2 .npz or .bvh")
    parser.add_argument("--profile", default="quality", choices=["quality", "low_latency", "live"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fast", action="store_true", help="send the audio as fast as the server takes it")
    parser.add_argument("--generate", action="store_true", help="one Generate call instead of a stream")
    args = parser.parse_args()

    frames_seen = [0]

    def progress(frames):
        frames_seen[0] += len(frames)
        print(f"\r{frames_seen[0]} frames", end="", file=sys.stderr, flush=True)

    with Client(args.server) as client:
        try:
            if args.generate:
                motion = client.generate(args.audio, speaker_id=args.speaker, style=args.style,
                                         profile=args.profile, seed=args.seed)
            else:
                motion = client.stream_file(args.audio, speaker_id=args.speaker, style=args.style,
                                            profile=args.profile, seed=args.seed, real_time=not args.fast,
                                            on_frames=progress)
        except GestureError as error:
            print(f"\n{error}", file=sys.stderr)
            return 1
    motion.save_npz(args.out)
    summary = motion.summary
    print(f"\n{motion.num_frames} frames for {summary.audio_seconds:.2f} s of audio -> {args.out} "
          f"(first frame after {summary.first_frame_latency_seconds:.3f} s; style from a reference: "
          f"{', '.join(motion.style_parts) or 'none'})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
