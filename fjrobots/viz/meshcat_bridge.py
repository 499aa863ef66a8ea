"""meshcat's server with its web page bound to one address (loopback by default).

meshcat 0.3.2's ``meshcat.servers.zmqserver`` binds its command socket (ZeroMQ) to 127.0.0.1
but its web server (tornado's ``app.listen(port)``) to every interface, ``0.0.0.0`` and
``[::]``: anyone on the network could open the page. :class:`BoundBridge` passes the address
to ``listen``; the ZeroMQ socket stays on 127.0.0.1 whatever the web address. On loopback it
also answers only requests whose ``Host`` is a loopback name or address (403 otherwise), so
a web page elsewhere cannot reach it through DNS rebinding (a name of its own that resolves
to 127.0.0.1). The command socket answers only a client that gives the token made for this
viewer (ZeroMQ PLAIN authentication; the token comes in the environment, :data:`TOKEN_ENV`),
so another user of the machine cannot drive the viewer.

Run as a script (``python meshcat_bridge.py --host 127.0.0.1``), by
:class:`fjrobots.viz.playback.MeshcatServer`; it imports meshcat only, not fjrobots, so the
server starts fast. It prints ``zmq_url=...`` and ``web_url=...`` like meshcat's own server.
"""

from __future__ import annotations

import argparse
import ipaddress
import os
import socket

__all__ = ["TOKEN_ENV", "TOKEN_USER", "host_allowed", "is_loopback", "parse_address", "url_host"]


def parse_address(host: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    """``host`` as an IP address, read as the C library reads it (``127.1``, ``0x7f.1`` and
    ``2130706433`` are 127.0.0.1); ``None`` for a name."""
    host = host.strip().strip("[]")
    try:
        return ipaddress.ip_address(host)
    except ValueError:
        pass
    if not host or any(c.isspace() for c in host):  # inet_aton ignores what follows a space
        return None
    try:
        return ipaddress.IPv4Address(socket.inet_aton(host))
    except OSError:
        return None


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 (in any form the C library reads) and ``localhost``."""
    if host.strip().lower() in ("localhost", "localhost."):
        return True
    address = parse_address(host)
    return address is not None and address.is_loopback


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


#: The environment variable that hands the bridge its command token, and the user name the
#: command socket's clients give with it (ZeroMQ PLAIN authentication).
TOKEN_ENV = "FJROBOTS_VIEWER_TOKEN"
TOKEN_USER = "fjrobots"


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

        def __init__(self, web_host: str, token: str | None = None, **kwargs) -> None:
            self.web_host, self.token = web_host, token
            super().__init__(host="127.0.0.1", **kwargs)
            self.web_url = f"http://{url_host(web_host)}:{self.fileserver_port}/static/"

        def setup_zmq(self, url):
            """meshcat's command socket, answering only clients that give the token."""
            if not self.token:
                return super().setup_zmq(url)
            import zmq
            from zmq.auth.thread import ThreadAuthenticator
            from zmq.eventloop.zmqstream import ZMQStream

            if getattr(self, "_auth", None) is None:
                self._auth = ThreadAuthenticator(self.context)
                self._auth.start()
                self._auth.configure_plain(domain="*", passwords={TOKEN_USER: self.token})
            sock = self.context.socket(zmq.REP)
            sock.plain_server = True
            try:
                sock.bind(url)
            except zmq.ZMQError:  # the port is taken: meshcat tries the next one
                sock.close(linger=0)
                raise
            stream = ZMQStream(sock)
            stream.on_recv(self.handle_zmq)
            return sock, stream, url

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
    bridge = _bridge_class()(args.host.strip("[]"), token=os.environ.pop(TOKEN_ENV, None))
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":  # pragma: no cover
    main()
