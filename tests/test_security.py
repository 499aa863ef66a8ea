"""Issue 15, safe by default: each numbered case of the issue has a test here.

1 the viewer listens on loopback only; 2 meshes (and a result's URDF) only from the folders the
user pointed at; 3-5 impossible URDF values refused before Pinocchio sees them; 6-8 outputs
checked before the work and written all or nothing, size limits up front, malformed results;
9-10 sweeps: one writer per CSV, no worker outlives its sweep.
"""

from __future__ import annotations

import ipaddress
import selectors
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fjrobots.cli import main

REPO = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------ 1. the viewer on loopback


def _start_play(path, *extra):
    """`fjrobots play PATH --loop ...` as a subprocess; (process, URL, stderr lines so far)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "fjrobots", "play", str(path), "--loop", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if sel.select(timeout=1.0):
            line = proc.stdout.readline()
            if line.startswith("meshcat viewer: http://"):
                return proc, line.split(": ", 1)[1].strip()
            if not line and proc.poll() is not None:
                break
    proc.kill()
    pytest.fail(f"`fjrobots play` printed no URL: {proc.communicate()[1][-2000:]}")


def _listening_addresses(proc) -> set[tuple[str, int]]:
    psutil = pytest.importorskip("psutil")
    out = set()
    for p in [psutil.Process(proc.pid), *psutil.Process(proc.pid).children(recursive=True)]:
        for c in p.net_connections(kind="inet"):
            if c.status == psutil.CONN_LISTEN:
                out.add((c.laddr.ip, c.laddr.port))
    return out


def _stop(proc) -> str:
    proc.terminate()
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return err


def test_the_live_viewer_listens_on_loopback_only(short_result_path):
    pytest.importorskip("meshcat")
    proc, url = _start_play(short_result_path)
    try:
        addrs = _listening_addresses(proc)
    finally:
        err = _stop(proc)
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    assert url.startswith("http://127.0.0.1:")
    assert port in {p for _, p in addrs} and len(addrs) >= 2, addrs  # web page and zmq
    assert all(ipaddress.ip_address(ip).is_loopback for ip, _ in addrs), addrs
    assert "warning" not in err


def test_play_host_shares_the_viewer_with_a_warning(short_result_path):
    pytest.importorskip("meshcat")
    proc, url = _start_play(short_result_path, "--host", "0.0.0.0")
    try:
        addrs = _listening_addresses(proc)
    finally:
        err = _stop(proc)
    port = int(url.rsplit(":", 1)[1].split("/")[0])
    assert ("0.0.0.0", port) in addrs
    zmq = [a for a in addrs if a[1] != port]
    assert zmq and all(ipaddress.ip_address(ip).is_loopback for ip, _ in zmq)  # commands: local
    assert "fjrobots: warning: --host 0.0.0.0: the viewer is not on loopback" in err
