"""A meshcat server bound to 127.0.0.1, run as its own process, and the handle that starts and stops it.

meshcat 0.3.2 binds its ZeroMQ socket to 127.0.0.1 but its web file server to every interface, and its server
process outlives a killed parent. :class:`MeshcatServer` runs meshcat's own bridge with the file server bound to
loopback (``python -m pinavoid.viz.server``), in a new process group, and stops that group on :meth:`stop`,
on exit of the context manager, and at interpreter exit. A busy port moves to the next free one (meshcat's own
search).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import subprocess
import sys
import time

from ..errors import PinavoidError

LOOPBACK = "127.0.0.1"


class ViewerError(PinavoidError):
    """The viewer could not start (server, browser geometry, mesh files)."""


class MeshcatServer:
    """A loopback-only meshcat server process.

    Attributes (after :meth:`start`):
        zmq_url: the ZeroMQ address the Python side sends to.
        web_url: the page a browser opens.
        pid: the server's process id.
    """

    def __init__(self) -> None:
        self.process: subprocess.Popen | None = None
        self.zmq_url = ""
        self.web_url = ""

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    def start(self, timeout: float = 20.0) -> MeshcatServer:
        """Start the server and wait until it prints its addresses."""
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-m", "pinavoid.viz.server"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
        )  # fmt: skip
        atexit.register(self.stop)
        deadline = time.monotonic() + timeout
        stdout = self.process.stdout
        while stdout is not None and not (self.zmq_url and self.web_url):
            if time.monotonic() > deadline or self.process.poll() is not None:
                stderr = self.process.stderr
                err = stderr.read().decode(errors="replace") if stderr and self.process.poll() is not None else ""
                self.stop()
                raise ViewerError(f"the meshcat server did not start: {err.strip().splitlines()[-1:] or 'timeout'}")
            line = stdout.readline().decode(errors="replace").strip()
            if line.startswith("zmq_url="):
                self.zmq_url = line.split("=", 1)[1]
            elif line.startswith("web_url="):
                self.web_url = line.split("=", 1)[1]
        return self

    def stop(self) -> None:
        """Stop the server's whole process group (idempotent)."""
        process, self.process = self.process, None
        if process is None or process.poll() is not None:
            return
        try:
            os.killpg(process.pid, signal.SIGTERM)
            process.wait(timeout=5)
        except (ProcessLookupError, PermissionError):
            pass
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=5)

    def visualizer(self):  # type: ignore[no-untyped-def]
        """A ``meshcat.Visualizer`` connected to this server (without meshcat's print of the URL)."""
        import contextlib
        import io

        import meshcat

        with contextlib.redirect_stdout(io.StringIO()):
            return meshcat.Visualizer(zmq_url=self.zmq_url)

    def __enter__(self) -> MeshcatServer:
        return self.start() if self.process is None else self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def main() -> None:
    """Run meshcat's bridge with its file server on 127.0.0.1 (the entry point of the server process)."""
    from meshcat.servers import zmqserver

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self):  # type: ignore[no-untyped-def]
            app = super().make_app()
            listen = app.listen
            app.listen = lambda port, **kwargs: listen(port, address=LOOPBACK, **kwargs)
            return app

    bridge = LoopbackBridge(host=LOOPBACK)
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")
    sys.stdout.flush()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()


if __name__ == "__main__":
    main()
