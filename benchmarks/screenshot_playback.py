"""Screenshot a playback.html in headless chromium (Playwright, the system chromium).

    python benchmarks/screenshot_playback.py runs/x/playback.html out.png [--t 3.0]

Waits for the animation, pauses it at --t [s] and writes a 960x640 PNG.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
        "--disable-background-networking", "--disable-component-update",
        "--disable-sync"]  # fmt: skip


def screenshot(html: Path, png: Path, t: float, chromium: str, camera=None) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=ARGS, headless=True)
        page = browser.new_page(viewport={"width": 960, "height": 640})
        page.goto(Path(html).resolve().as_uri())
        page.wait_for_function("() => window.viewer && viewer.animator.actions.length > 0",
                               timeout=60_000)  # fmt: skip
        page.wait_for_timeout(1500)
        if camera is not None:  # world (x, y, z), z up -> three.js (x, z, -y)
            x, y, z = camera
            page.evaluate(f"() => {{ viewer.camera.position.set({x}, {z}, {-y}); "
                          "viewer.controls.update(); }")  # fmt: skip
        page.evaluate(f"() => {{ viewer.animator.pause(); viewer.animator.seek({t}); }}")
        page.wait_for_timeout(500)
        page.screenshot(path=str(png))
        browser.close()


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("html", type=Path)
    ap.add_argument("png", type=Path)
    ap.add_argument("--t", type=float, default=3.0, help="time shown [s]")
    ap.add_argument(
        "--camera",
        type=float,
        nargs=3,
        default=None,
        metavar=("X", "Y", "Z"),
        help="camera position in the world frame [m] (z up)",
    )
    ap.add_argument("--chromium", default=os.environ.get("FJROBOTS_CHROMIUM", "/usr/bin/chromium"))
    a = ap.parse_args()
    screenshot(a.html, a.png, a.t, a.chromium, a.camera)
    print(f"wrote {a.png}")
