"""A Meshcat server on the loopback interface only, for the live viewer (``biped5 view``).

It serves whatever a ``meshcat.Visualizer`` draws and knows nothing of walks: ``biped5.viz``
draws a walk log into it (``viz.view_log``, ``viz.loop_walk``).

Meshcat 0.3.2's server (``meshcat.servers.zmqserver``, started by ``meshcat.Visualizer()``)
opens two listening sockets: a ZeroMQ REP socket for the Python client, bound to
``tcp://127.0.0.1:6000`` (or the next free port), and the Tornado web server that serves
the viewer page and its websocket, started with ``app.listen(port)`` and no address, so on
**every interface** (0.0.0.0 and [::], port 7000 or the next free one): anyone on the
network could watch. Its command line has no option to change that.

``start_server`` runs meshcat's bridge in a thread of this process instead, with both
sockets bound by this module to 127.0.0.1 (IPv4 loopback, nothing on IPv6) on free ports
the system picks (or the HTTP port asked for), and connects a ``meshcat.Visualizer`` to it.
Nothing else listens. There is no server process, so none can be orphaned; ``close()``
(also run at exit) stops the thread and closes the sockets.
"""

from __future__ import annotations

import asyncio
import atexit
import contextlib
import io
import threading

import meshcat
import tornado.httpserver
import tornado.ioloop
import tornado.netutil
import tornado.web
import zmq
from meshcat.servers.tree import SceneTree
from meshcat.servers.zmqserver import (
    VIEWER_HTML,
    VIEWER_ROOT,
    StaticFileHandlerNoCache,
    WebSocketHandler,
    ZMQWebSocketBridge,
)

from .errors import Biped5Error

__all__ = ["LOOPBACK", "LiveServer", "start_server"]

LOOPBACK = "127.0.0.1"
START_TIMEOUT = 10.0  # [s] for the server thread to bind its sockets


class _QuietWebSocketHandler(WebSocketHandler):
    """Meshcat's websocket handler without its "opened:" / "closed:" lines on stderr."""

    def open(self) -> None:
        self.bridge.websocket_pool.add(self)
        self.bridge.send_scene(self)

    def on_close(self) -> None:
        self.bridge.websocket_pool.discard(self)


def _no_access_log(handler) -> None:
    """Tornado access-log hook that drops the per-request lines (a browser's 404 for
    /favicon.ico would land on stderr); uncaught handler errors are still logged."""


class _LoopbackBridge(ZMQWebSocketBridge):
    """Meshcat's ZMQ-websocket bridge with both listening sockets on 127.0.0.1.

    Replaces the base ``__init__`` (which scans ports from 7000 and listens on all
    interfaces) and keeps every attribute meshcat's handlers use. Build it in the thread
    whose event loop will run it.
    """

    def __init__(self, http_port: int = 0) -> None:
        self.host = LOOPBACK
        self.websocket_pool = set()
        self.tree = SceneTree()
        self.app = self.make_app()
        self.ioloop = tornado.ioloop.IOLoop.current()
        sockets = tornado.netutil.bind_sockets(http_port, address=LOOPBACK)  # IPv4 only
        try:
            self.zmq_socket, self.zmq_stream, _ = self.setup_zmq(f"tcp://{LOOPBACK}:*")
        except zmq.ZMQError:
            for s in sockets:
                s.close()
            raise
        self.zmq_url = self.zmq_socket.getsockopt_string(zmq.LAST_ENDPOINT)
        self.http_server = tornado.httpserver.HTTPServer(self.app)
        self.http_server.add_sockets(sockets)
        self.fileserver_port = sockets[0].getsockname()[1]
        self.web_url = f"http://{LOOPBACK}:{self.fileserver_port}/static/"

    def make_app(self) -> tornado.web.Application:
        return tornado.web.Application([
            (r"/static/(.*)", StaticFileHandlerNoCache, {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML}),
            (r"/", _QuietWebSocketHandler, {"bridge": self}),
        ], log_function=_no_access_log)

    def shut(self) -> None:
        """Close the websockets and both listening sockets (on the bridge's own loop)."""
        for websocket in list(self.websocket_pool):
            websocket.close()
        self.http_server.stop()
        self.zmq_stream.close(linger=0)  # and its socket


class LiveServer:
    """A loopback Meshcat server running in a thread, and a visualizer connected to it.

    Use ``start_server`` to make one; ``close()`` it (or use it as a context manager).

    Attributes:
        viewer: the connected ``meshcat.Visualizer``.
        url: the viewer page, ``http://127.0.0.1:PORT/static/``.
        zmq_url: the bridge's command socket, ``tcp://127.0.0.1:PORT``.
    """

    def __init__(self, http_port: int = 0) -> None:
        self._bridge: _LoopbackBridge | None = None
        self._error: BaseException | None = None
        ready = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(http_port, ready),
                                        name="biped5-meshcat", daemon=True)
        self._thread.start()
        if not ready.wait(START_TIMEOUT):
            raise Biped5Error(f"the Meshcat server did not start within {START_TIMEOUT} s")
        if self._error is not None:
            raise Biped5Error(f"cannot serve the viewer on {LOOPBACK}:{http_port}: {self._error}")
        self.url, self.zmq_url = self._bridge.web_url, self._bridge.zmq_url
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL on connecting
                self.viewer = meshcat.Visualizer(zmq_url=self.zmq_url)
        except BaseException:
            self._stop()
            raise
        atexit.register(self.close)

    def _run(self, http_port: int, ready: threading.Event) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            self._bridge = _LoopbackBridge(http_port)
        except Exception as error:  # port taken or not allowed, ZMQ error
            self._error = error
            loop.close()
            return
        finally:
            ready.set()
        self._bridge.run()  # until close() stops the loop
        self._bridge.shut()
        loop.run_until_complete(asyncio.sleep(0))  # let the closes run their callbacks
        loop.close()

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def close(self) -> None:
        """Disconnect the visualizer, stop the server thread and close its sockets."""
        atexit.unregister(self.close)
        self._stop()
        self.viewer.window.zmq_socket.close(linger=0)

    def _stop(self) -> None:
        if self.running:
            self._bridge.ioloop.add_callback(self._bridge.ioloop.stop)  # thread-safe
            self._thread.join(START_TIMEOUT)

    def __enter__(self) -> "LiveServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def start_server(http_port: int = 0) -> LiveServer:
    """Start a Meshcat server listening on 127.0.0.1 only, and connect a visualizer.

    Args:
        http_port: port of the viewer page and its websocket; 0 lets the system pick a
            free one. The ZMQ command socket always gets a free port.

    Returns:
        The running server: ``.viewer`` (a ``meshcat.Visualizer``) and ``.url``.

    Raises:
        Biped5Error: the port cannot be bound, or the server did not start.
    """
    return LiveServer(http_port)
