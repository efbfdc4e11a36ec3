"""The runtime image's files are complete: scripts/stage_runtime.sh's stage,
alone with glibc (what debian:bookworm-slim adds), runs the executables and
serves a Generate call.

The stage and the libc6 package's libraries are put in an empty root, and
each executable runs there through chroot in a user namespace (unshare -r):
nothing of the build machine's /usr can be found. LD_BIND_NOW=1 makes the
loader resolve every symbol at start, so a library the stage lacks, or a
DT_NEEDED entry stage_runtime.sh removed from libtorch_cpu that was used
after all, fails here rather than in production. Then persona-server runs in
that root and the build's persona-client, outside it, checks health and
generates motion for three seconds of synthetic speech.

    runtime_closure_test.py --bin-dir build/bin

Skipped (77) without built executables; where user namespaces are off only
the size check runs.
"""

import math
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import unittest
import wave
import zipfile

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EXECUTABLES = ["persona-server", "persona-client", "persona-bench", "persona-train"]
# docs/operations.md, "Container image": the image is the slim base plus the
# stage and the model directory.
IMAGE_BUDGET_MB = 600
SLIM_BASE_MB = 75  # debian:bookworm-slim, uncompressed.
BIN_DIR = None
STAGE = None
ROOT = None  # None where user namespaces are off: the chroot cases skip.
NO_ROOT = "user namespaces are off here (unshare -r fails); the image build runs the same check"




def glibc_files():
    """The libc6 package's shared libraries and loader (debian:bookworm-slim has them)."""
    listed = subprocess.run(["dpkg", "-L", "libc6"], capture_output=True, text=True, check=True).stdout.split()
    return [f for f in listed if re.search(r"\.so(\.\d+)*$", f) and os.path.isfile(f) and "/gconv/" not in f]


def make_root(stage):
    root = tempfile.mkdtemp(prefix="persona-runtime-root-", dir=os.environ.get("TEST_TMPDIR"))
    for directory in ("dev", "proc", "tmp", "opt/persona", "lib64"):
        os.makedirs(os.path.join(root, directory), exist_ok=True)
    for path in glibc_files():
        target = os.path.join(root, path.lstrip("/"))
        os.makedirs(os.path.dirname(target), exist_ok=True)
        shutil.copy2(os.path.realpath(path), target)
    loader = os.path.join(root, "lib64", "ld-linux-x86-64.so.2")
    if not os.path.exists(loader):
        os.symlink("/lib/x86_64-linux-gnu/ld-linux-x86-64.so.2", loader)
    shutil.copytree(stage, os.path.join(root, "opt", "persona"), dirs_exist_ok=True, symlinks=True)
    shutil.copytree(os.path.join(REPO, "models", "default"), os.path.join(root, "opt", "persona", "models", "default"))
    return root


def in_root(command, **popen):
    """`command` run inside ROOT with the image's environment, as a Popen."""
    script = ('mount --rbind /dev "$0/dev" && mount --rbind /proc "$0/proc" && '
              'exec env -i LD_BIND_NOW=1 LD_LIBRARY_PATH=/opt/persona/lib OMP_WAIT_POLICY=PASSIVE '
              'OPENBLAS_CORETYPE="$OPENBLAS_CORETYPE" "$CHROOT" "$0" "$@"')
    chroot = shutil.which("chroot") or "/usr/sbin/chroot"
    return subprocess.Popen(["unshare", "--user", "--map-root-user", "--mount", "sh", "-c", script, ROOT, *command],
                            env=dict(os.environ, CHROOT=chroot), **popen)


def write_speech_like_wav(path, seconds=3.0, rate=16000):
    """Syllable-rate bursts of a voiced harmonic tone (enough for features and onsets)."""
    frames = bytearray()
    for n in range(int(seconds * rate)):
        t = n / rate
        envelope = max(0.0, math.sin(2 * math.pi * 4 * t)) ** 2
        voiced = sum(math.sin(2 * math.pi * 140 * k * t) / k for k in range(1, 6))
        frames += struct.pack("<h", int(8000 * envelope * voiced / 2.3))
    with wave.open(path, "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(rate)
        out.writeframes(bytes(frames))


class RuntimeClosureTest(unittest.TestCase):
    def setUp(self):
        if ROOT is None and self._testMethodName != "test_stage_fits_the_image_budget":
            self.skipTest(NO_ROOT)

    def test_every_executable_loads_with_all_symbols_bound(self):
        for name in EXECUTABLES:
            with self.subTest(executable=name):
                run = in_root([f"/opt/persona/bin/{name}", "--version"], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
                output, _ = run.communicate(timeout=120)
                self.assertEqual(run.returncode, 0, f"{name} in the runtime root:\n{output}")
                self.assertIn(name, output)

    def test_stage_fits_the_image_budget(self):
        shipped = [STAGE, os.path.join(REPO, "models", "default")]
        stage_mb = sum(os.path.getsize(os.path.join(d, f)) for top in shipped for d, _, files in os.walk(top)
                       for f in files) / 1e6
        self.assertLessEqual(stage_mb + SLIM_BASE_MB, IMAGE_BUDGET_MB,
                             f"stage {stage_mb:.0f} MB + base {SLIM_BASE_MB} MB is over {IMAGE_BUDGET_MB} MB")

    def test_server_in_the_runtime_root_generates_motion(self):
        server = in_root(["/opt/persona/bin/persona-server", "--port=0", "--metrics_port=-1",
                          "--listen_address=127.0.0.1", "--model=/opt/persona/models/default"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        lines, port, ready = [], [], threading.Event()

        def pump():
            for line in server.stderr:
                lines.append(line)
                found = re.search(r"\bgrpc_port=(\d+)", line)
                if found and not port:
                    port.append(int(found.group(1)))
                    ready.set()
            ready.set()

        reader = threading.Thread(target=pump, daemon=True)
        reader.start()
        try:
            ready.wait(300)
            self.assertTrue(port, "persona-server did not start in the runtime root:\n" + "".join(lines[-30:]))
            target = f"127.0.0.1:{port[0]}"
            client = os.path.join(BIN_DIR, "persona-client")
            health = subprocess.run([client, "health", f"--server={target}", "--timeout_seconds=30"],
                                    capture_output=True, text=True, timeout=60)
            self.assertEqual(health.returncode, 0, health.stdout + health.stderr)
            with tempfile.TemporaryDirectory(dir=os.environ.get("TEST_TMPDIR")) as work:
                audio, motion = os.path.join(work, "speech.wav"), os.path.join(work, "motion.npz")
                write_speech_like_wav(audio)
                generate = subprocess.run([client, "generate", f"--server={target}", f"--audio={audio}",
                                           f"--out={motion}"], capture_output=True, text=True, timeout=600)
                self.assertEqual(generate.returncode, 0, generate.stdout + generate.stderr)
                with zipfile.ZipFile(motion) as archive:
                    header = archive.read("poses.npy")[:128].decode("latin-1")
                self.assertRegex(header, r"'shape': \(90, 165\)", "3 s of audio give 90 frames")
        finally:
            server.terminate()
            try:
                server.wait(60)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()
            reader.join(30)
            server.stderr.close()


def main():
    global BIN_DIR, STAGE, ROOT
    args = sys.argv[1:]
    if len(args) < 2 or args[0] != "--bin-dir":
        print(__doc__, file=sys.stderr)
        return 2
    BIN_DIR, rest = args[1], args[2:]
    if not all(os.path.exists(os.path.join(BIN_DIR, name)) for name in EXECUTABLES):
        print(f"skipped: the executables are not all built in {BIN_DIR}", file=sys.stderr)
        return 77
    namespaces = subprocess.run(["unshare", "--user", "--map-root-user", "--mount", "true"],
                                capture_output=True).returncode == 0
    STAGE = tempfile.mkdtemp(prefix="persona-runtime-stage-", dir=os.environ.get("TEST_TMPDIR"))
    try:
        subprocess.run([os.path.join(REPO, "scripts", "stage_runtime.sh"), BIN_DIR, STAGE], check=True)
        if namespaces:
            ROOT = make_root(STAGE)
        else:
            print(f"the chroot cases skip: {NO_ROOT}", file=sys.stderr)
        result = unittest.main(module="__main__", argv=[sys.argv[0]] + rest, exit=False, verbosity=2).result
    finally:
        shutil.rmtree(STAGE, ignore_errors=True)
        if ROOT:
            shutil.rmtree(ROOT, ignore_errors=True)
    return 0 if result.wasSuccessful() else 1


if __name__ == "__main__":
    sys.exit(main())
