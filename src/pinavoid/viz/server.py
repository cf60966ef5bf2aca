"""A meshcat server bound to 127.0.0.1, run as its own process, and the handle that starts and stops it.

meshcat 0.3.2 binds its ZeroMQ socket to 127.0.0.1 but its web file server to every interface, and its server
process outlives a killed parent. :class:`MeshcatServer` runs meshcat's own bridge with the file server bound to
loopback (``python -m pinavoid.viz.server PARENT_PID``), in a new process group, and stops that group on
:meth:`stop`, on exit of the context manager and at interpreter exit; the server also exits by itself as soon as
its parent process is gone (SIGTERM, SIGHUP, SIGKILL). A busy port moves to the next free one (meshcat's search).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import subprocess
import sys
import time
from typing import Any

from ..errors import PinavoidError

LOOPBACK = "127.0.0.1"

#: JavaScript for every viewer page, after ``viewer`` is made: meshcat 0.3.2 merges a multi-material DAE mesh (the UR
#: arms' links) into one group whose material is an array, which three.js does not draw; after each ``set_object``
#: such groups get their first material
VIEWER_FIXES_JS = """
function pinavoid_fix_materials(root) {
  root.traverse(o => {
    if (Array.isArray(o.material)) o.material = o.material.map(m => Array.isArray(m) ? m[0] : m);
  });
}
(function () {
  const handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (command) {
    handle(command);
    if (command.type === "set_object") pinavoid_fix_materials(viewer.scene);
  };
})();
"""

#: the live viewer's page: meshcat's own, with :data:`VIEWER_FIXES_JS`
_INDEX = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>pinavoid viewer</title>
<style>body { margin: 0; } #meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }</style></head>
<body>
<div id="meshcat-pane"></div>
<script type="text/javascript" src="main.min.js"></script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
FIXES
try { viewer.connect(); } catch (e) { console.info("Not connected to MeshCat websocket server: ", e); }
</script>
</body>
</html>
""".replace("FIXES", VIEWER_FIXES_JS)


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
        self._registered = False
        self._errors: Any = None

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    def start(self, timeout: float = 20.0) -> MeshcatServer:
        """Start the server and wait (at most ``timeout`` [s]) until it prints its addresses.

        The server watches this process: it exits by itself when its parent dies, even by SIGKILL.
        """
        import queue
        import tempfile
        import threading

        errors = tempfile.TemporaryFile()  # noqa: SIM115 (the server's stderr for its whole life; closed in stop())
        self._errors = errors
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-m", "pinavoid.viz.server", str(os.getpid())],
            stdout=subprocess.PIPE, stderr=errors, stdin=subprocess.DEVNULL, start_new_session=True,
        )  # fmt: skip
        if not self._registered:
            atexit.register(self.stop)
            self._registered = True
        lines: queue.Queue[str] = queue.Queue()

        def read(stream) -> None:  # type: ignore[no-untyped-def]
            for raw in iter(stream.readline, b""):
                lines.put(raw.decode(errors="replace").strip())

        threading.Thread(target=read, args=(self.process.stdout,), daemon=True).start()
        deadline = time.monotonic() + timeout
        while not (self.zmq_url and self.web_url):
            try:
                line = lines.get(timeout=max(0.01, min(0.5, deadline - time.monotonic())))
            except queue.Empty:
                line = ""
            if line.startswith("zmq_url="):
                self.zmq_url = line.split("=", 1)[1]
            elif line.startswith("web_url="):
                self.web_url = line.split("=", 1)[1]
            elif time.monotonic() > deadline or self.process.poll() is not None:
                self.stop()
                errors.seek(0)
                tail = errors.read().decode(errors="replace").strip().splitlines()[-1:] or ["no answer in time"]
                raise ViewerError(f"the meshcat server did not start: {tail[0]}")
        return self

    def stop(self) -> None:
        """Stop the server's whole process group (idempotent)."""
        process, self.process = self.process, None
        if self._errors is not None and process is not None and process.poll() is not None:
            self._errors.close()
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

    def visualizer(self, timeout: float = 10.0):  # type: ignore[no-untyped-def]
        """A ``meshcat.Visualizer`` connected to this server (without meshcat's print of the URL). A command the
        server does not answer within ``timeout`` [s] raises ``zmq.Again`` instead of blocking forever."""
        import contextlib
        import io

        import meshcat
        import zmq

        with contextlib.redirect_stdout(io.StringIO()):
            vis = meshcat.Visualizer(zmq_url=self.zmq_url)
        vis.window.zmq_socket.setsockopt(zmq.RCVTIMEO, int(timeout * 1000))
        vis.window.zmq_socket.setsockopt(zmq.LINGER, 0)
        return vis

    def __enter__(self) -> MeshcatServer:
        return self.start() if self.process is None else self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def main() -> None:
    """Run meshcat's bridge with its file server on 127.0.0.1 (the entry point of the server process)."""
    import tornado.web
    from meshcat.servers import zmqserver

    class Index(tornado.web.RequestHandler):
        def get(self, *args: str) -> None:
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.set_header("Cache-Control", "no-store")
            self.write(_INDEX)

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self):  # type: ignore[no-untyped-def]
            app = tornado.web.Application([
                (r"/static/(index\.html)?", Index),
                (r"/static/(.*)", zmqserver.StaticFileHandlerNoCache,
                 {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                (r"/", zmqserver.WebSocketHandler, {"bridge": self}),
            ])  # fmt: skip
            listen = app.listen
            app.listen = lambda port, **kwargs: listen(port, address=LOOPBACK, **kwargs)
            return app

    parent = int(sys.argv[1]) if len(sys.argv) > 1 else None
    if parent is not None:
        import threading

        def watch() -> None:  # the parent died (even by SIGKILL): we were re-parented, stop
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(0)

        threading.Thread(target=watch, daemon=True).start()
    bridge = LoopbackBridge(host=LOOPBACK)
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")
    sys.stdout.flush()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()


if __name__ == "__main__":
    main()
