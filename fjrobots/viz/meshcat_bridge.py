"""meshcat's server with its web page bound to one address (loopback by default).

meshcat 0.3.2's ``meshcat.servers.zmqserver`` binds its command socket (ZeroMQ) to 127.0.0.1
but its web server (tornado's ``app.listen(port)``) to every interface, ``0.0.0.0`` and
``[::]``: anyone on the network could open the page. :class:`BoundBridge` passes the address
to ``listen``; the ZeroMQ socket stays on 127.0.0.1 whatever the web address.

Run as a script (``python meshcat_bridge.py --host 127.0.0.1``), by
:class:`fjrobots.viz.playback.MeshcatServer`; it imports meshcat only, not fjrobots, so the
server starts fast. It prints ``zmq_url=...`` and ``web_url=...`` like meshcat's own server.
"""

from __future__ import annotations

import argparse
import ipaddress

__all__ = ["is_loopback", "url_host"]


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


def _bridge_class():
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class BoundBridge(ZMQWebSocketBridge):
        """``ZMQWebSocketBridge`` whose web server listens on ``web_host`` only."""

        def __init__(self, web_host: str, **kwargs) -> None:
            self.web_host = web_host
            super().__init__(host="127.0.0.1", **kwargs)
            self.web_url = f"http://{url_host(web_host)}:{self.fileserver_port}/static/"

        def make_app(self):
            app = super().make_app()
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
