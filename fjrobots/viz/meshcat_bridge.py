"""meshcat's server with its web page bound to one address (loopback by default).

meshcat 0.3.2's ``meshcat.servers.zmqserver`` binds its command socket (ZeroMQ) to 127.0.0.1
but its web server (tornado's ``app.listen(port)``) to every interface, ``0.0.0.0`` and
``[::]``: anyone on the network could open the page. :class:`BoundBridge` passes the address
to ``listen``; the ZeroMQ socket stays on 127.0.0.1 whatever the web address. On loopback it
also answers only requests whose ``Host`` is a loopback name (403 otherwise), so a web page
elsewhere cannot reach it through DNS rebinding (a name of its own that resolves to
127.0.0.1).

Run as a script (``python meshcat_bridge.py --host 127.0.0.1``), by
:class:`fjrobots.viz.playback.MeshcatServer`; it imports meshcat only, not fjrobots, so the
server starts fast. It prints ``zmq_url=...`` and ``web_url=...`` like meshcat's own server.
"""

from __future__ import annotations

import argparse
import ipaddress

__all__ = ["host_allowed", "is_loopback", "url_host"]


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and ``localhost``."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def url_host(host: str) -> str:
    """``host`` as it goes into a URL (IPv6 addresses in brackets)."""
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def host_allowed(header: str | None, web_host: str) -> bool:
    """Whether a request's ``Host`` header may reach a server listening on ``web_host``: any
    when it was shared on purpose (not loopback), else a loopback name or address only."""
    if not is_loopback(web_host):
        return True
    name = (header or "").strip()
    if name.startswith("["):
        name = name[1:].split("]", 1)[0]
    elif name.count(":") == 1:
        name = name.split(":", 1)[0]
    return bool(name) and is_loopback(name)


def _bridge_class():
    import tornado.web
    from meshcat.servers import zmqserver
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    def guarded(handler):
        class Guarded(handler):
            def prepare(self):
                if not host_allowed(self.request.headers.get("Host"), self.application.web_host):
                    raise tornado.web.HTTPError(403)
                return super().prepare()

        return Guarded

    class BoundBridge(ZMQWebSocketBridge):
        """``ZMQWebSocketBridge`` whose web server listens on ``web_host`` only."""

        def __init__(self, web_host: str, **kwargs) -> None:
            self.web_host = web_host
            super().__init__(host="127.0.0.1", **kwargs)
            self.web_url = f"http://{url_host(web_host)}:{self.fileserver_port}/static/"

        def make_app(self):
            app = tornado.web.Application([
                (r"/static/(.*)", guarded(zmqserver.StaticFileHandlerNoCache),
                 {"path": zmqserver.VIEWER_ROOT, "default_filename": zmqserver.VIEWER_HTML}),
                (r"/", guarded(zmqserver.WebSocketHandler), {"bridge": self}),
            ])  # meshcat's routes, each behind the Host check
            app.web_host = self.web_host
            listen = app.listen
            app.listen = lambda port, **kw: listen(port, address=self.web_host, **kw)
            return app

    return BoundBridge


def main(argv: list[str] | None = None) -> None:  # pragma: no cover - runs in the subprocess
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1", help="address of the web page")
    args = parser.parse_args(argv)
    bridge = _bridge_class()(args.host.strip("[]"))
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":  # pragma: no cover
    main()
