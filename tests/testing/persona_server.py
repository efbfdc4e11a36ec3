"""persona-server as a child process on free ports, for the Python tests.

    server = Server(bin_dir, ["--stalled_reader_timeout_seconds=2"])
    ... connect to server.target ...
    server.stop()

and the tests' common command line (--bin-dir, unittest's own arguments):
see test_main.

Its stderr (the server's log) is kept in `lines` for failure messages.
"""

import argparse
import os
import re
import subprocess
import sys
import threading
import unittest


class Server:
    """persona-server on free ports; its stderr kept for failures."""

    def __init__(self, bin_dir, flags=()):
        self.process = subprocess.Popen(
            [os.path.join(bin_dir, "persona-server"), "--port=0", "--metrics_port=-1", "--listen_address=127.0.0.1",
             *flags],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            env=dict(os.environ, OMP_WAIT_POLICY="PASSIVE"))
        self.lines, self.port = [], None
        ready = threading.Event()

        def pump():
            for line in self.process.stderr:
                self.lines.append(line)
                found = re.search(r"\bgrpc_port=(\d+)", line)
                if found and self.port is None:
                    self.port = int(found.group(1))
                    ready.set()
            ready.set()

        threading.Thread(target=pump, daemon=True).start()
        ready.wait(180)
        if self.port is None:
            raise RuntimeError("persona-server did not start:\n" + "".join(self.lines[-30:]))
        self.target = f"127.0.0.1:{self.port}"

    def stop(self):
        self.process.terminate()
        self.process.wait(60)


def test_main(on_start=None, on_stop=None):
    """Runs the calling module's unittest cases with --bin-dir DIR parsed off
    the command line: `on_start(bin_dir)` before them, `on_stop()` after.
    Returns the exit code: 0, 1 on a failure, 77 (skipped) without a built
    persona-server."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--bin-dir", required=True)
    args, rest = parser.parse_known_args()
    if not os.path.exists(os.path.join(args.bin_dir, "persona-server")):
        print(f"skipped: {args.bin_dir}/persona-server is not built", file=sys.stderr)
        return 77
    if on_start:
        on_start(args.bin_dir)
    try:
        result = unittest.main(module="__main__", argv=[sys.argv[0]] + rest, exit=False, verbosity=2).result
    finally:
        if on_stop:
            on_stop()
    return 0 if result.wasSuccessful() else 1
