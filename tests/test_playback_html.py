"""The standalone playback HTML, opened in a real headless browser (Debian's chromium).

Checks what a person would: the robot is drawn (the page differs from the same scene exported
with the robot hidden), the animation advances (two seek times give different images, and the
drawn link sits where Pinocchio's forward kinematics puts it), it loops and has meshcat's
controls, and the page requests nothing from the network.

Needs chromium and Playwright for Python (`apt-get install -y chromium`, `pip install
playwright`; never `playwright install`). Without them the tests skip with that message, or
fail when FJROBOTS_REQUIRE_BROWSER or CI is set (CI installs the browser, see .ci/run).
"""

from __future__ import annotations

import io
import os
import re
import shutil

import numpy as np
import pytest
from playback_support import T_SHORT

pytest.importorskip("meshcat", reason='playback needs meshcat: pip install "fjrobots[viz]"')

CHROMIUM = os.environ.get("FJROBOTS_CHROMIUM", "/usr/bin/chromium")
HOW = ("install it with `apt-get update && apt-get install -y chromium` and `pip install "
       "playwright` (do not run `playwright install`; the test uses the system chromium, or the "
       "one named by FJROBOTS_CHROMIUM)")  # fmt: skip
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update",
        "--disable-sync"]  # fmt: skip
VIEWPORT = {"width": 640, "height": 480}
FPS = 30.0
LOCAL_SCHEMES = ("file:", "data:", "blob:")


def _no_browser(why: str):
    msg = f"No headless browser for the HTML playback test: {why}. To run it, {HOW}."
    if os.environ.get("FJROBOTS_REQUIRE_BROWSER") or os.environ.get("CI"):
        pytest.fail(msg)
    pytest.skip(msg)


@pytest.fixture(scope="module")
def html_files(short_result, tmp_path_factory):
    from fjrobots.viz.playback import write_html

    d = tmp_path_factory.mktemp("html")
    shown = write_html(short_result, d / "playback.html", fps=FPS)
    hidden = write_html(short_result, d / "hidden.html", fps=FPS, robot_visible=False)
    return shown, hidden


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    try:
        from playwright.sync_api import Error, sync_playwright
    except ImportError:
        _no_browser("Playwright for Python is not installed")
    if not (os.path.isfile(CHROMIUM) or shutil.which(CHROMIUM)):
        _no_browser(f"{CHROMIUM} does not exist")
    pw = sync_playwright().start()
    try:
        ctx = pw.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=CHROMIUM,
            args=ARGS, headless=True, viewport=VIEWPORT)  # fmt: skip
    except Error as e:
        pw.stop()
        _no_browser(f"chromium at {CHROMIUM} did not start ({str(e).splitlines()[0]})")
    yield ctx
    ctx.close()
    pw.stop()


class Page:
    """One loaded playback page, with the requests it made."""

    def __init__(self, ctx, path) -> None:
        self.requests: list[str] = []
        self.page = ctx.new_page()
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.goto(path.as_uri())
        # The page replays the scene from data: URLs asynchronously: wait for the animation
        # and for the meshes of every copy of the robot.
        self.page.wait_for_function("""() => window.viewer && viewer.animator.actions.length > 0
            && ["robot", "reference"].every(c => viewer.scene_tree.find(
                   ["meshcat", c, "visuals", "link3_0", "<object>"]).object.type === "Mesh")""",
                                    timeout=30_000)  # fmt: skip
        self.page.wait_for_timeout(200)

    def seek(self, t: float) -> None:
        self.page.evaluate(f"() => {{ viewer.animator.pause(); viewer.animator.seek({t}); }}")
        self.page.evaluate("() => new Promise(r => requestAnimationFrame("
                           "() => requestAnimationFrame(r)))")  # fmt: skip

    def image(self) -> np.ndarray:
        from PIL import Image

        png = self.page.screenshot()
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)

    def close(self) -> None:
        self.page.close()


def _changed(a: np.ndarray, b: np.ndarray) -> int:
    """Pixels whose colour differs by more than a few levels."""
    return int(np.count_nonzero(np.abs(a - b).max(axis=2) > 8))


def test_html_names_no_remote_resource(html_files):
    shown, _ = html_files
    text = shown.read_text(encoding="utf-8")
    assert "<script src" not in text and "<link " not in text
    urls = set(re.findall(r"""(?:https?|wss?)://[^\s"'<>)\\]+""", text))
    # XML namespace names inside three.js are identifiers, not requests; the websocket URL is
    # the default of meshcat's Viewer.connect(), which only the live viewer's page calls.
    allowed = {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg",
               "ws://${location.host}`"}  # fmt: skip
    assert urls <= allowed, urls
    page_script = text[text.rindex("new MeshCat.Viewer"):]
    assert ".connect(" not in page_script


def test_page_requests_nothing_from_the_network(browser, html_files):
    shown, _ = html_files
    p = Page(browser, shown)
    p.seek(0.2)
    p.page.wait_for_timeout(300)
    p.close()
    assert p.requests, "no request recorded at all: the page did not load"
    remote = [u for u in p.requests if not u.startswith(LOCAL_SCHEMES)]
    assert remote == []


def test_robot_is_drawn(browser, html_files):
    shown, hidden = html_files
    images = {}
    for name, path in (("shown", shown), ("hidden", hidden)):
        p = Page(browser, path)
        p.seek(0.25)
        images[name] = p.image()
        images[name + " again"] = p.image()
        p.close()
    # Rendering is deterministic, so any difference below is the robot.
    assert _changed(images["shown"], images["shown again"]) == 0
    assert _changed(images["hidden"], images["hidden again"]) == 0
    assert _changed(images["shown"], images["hidden"]) > 300


def test_animation_advances_and_follows_the_run(browser, html_files, short_result):
    import pinocchio as pin

    from fjrobots.viz.playback import frame_times, robot_geometry

    shown, _ = html_files
    geom = robot_geometry(short_result)
    gm = geom.visual_model
    data, gdata = geom.model.createData(), gm.createData()
    t = frame_times(short_result, FPS)
    p = Page(browser, shown)
    imgs = []
    for k in (0, len(t) - 1):
        p.seek(k / FPS)
        imgs.append(p.image())
        # Where the page drew the last link, and where forward kinematics puts it at q(t_k).
        drawn = p.page.evaluate(
            '() => viewer.scene_tree.find(["meshcat", "robot", "visuals", "link3_0"])'
            ".object.position.toArray()")  # fmt: skip
        q = [np.interp(t[k], short_result.t, short_result.q[:, j]) for j in range(3)]
        pin.forwardKinematics(geom.model, data, np.array(q))
        pin.updateGeometryPlacements(geom.model, data, gm, gdata)
        expected = gdata.oMg[gm.getGeometryId("link3_0")].translation
        np.testing.assert_allclose(drawn, expected, atol=1e-5)
    p.close()
    assert t[-1] == pytest.approx(T_SHORT, abs=1 / FPS)
    assert _changed(imgs[0], imgs[1]) > 300


def test_page_loops_and_has_playback_controls(browser, html_files):
    shown, _ = html_files
    p = Page(browser, shown)
    state = p.page.evaluate("""() => {
        const a = viewer.animator;
        const folder = a.folder.__folders["default"];
        return {
            playing: a.playing,
            duration: a.duration,
            repeatForever: a.actions.every(x => x.repetitions === Infinity),
            controls: folder.__controllers.map(c => c.property),
        };
    }""")
    p.close()
    assert state["playing"] is True
    assert state["repeatForever"] is True
    assert state["duration"] == pytest.approx(np.floor(T_SHORT * FPS) / FPS, abs=1e-6)
    assert {"play", "pause", "time"} <= set(state["controls"])
