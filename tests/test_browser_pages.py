"""A lift recording and the report page in headless Chromium: no console error, nothing fetched,
a drawn canvas, a replay still playing 5 s after load, and layouts that fit a phone.

Chromium is driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``: commands
on its fd 3, replies and events on its fd 4, each a JSON text ended by a NUL byte): no port is
opened, and host names resolve to nothing, so a page can reach only its own files. The tests are
skipped only when no Chromium binary is installed (``make test`` installs Debian's as root; the
environment variable DRAKE_GRASP_CHROMIUM names another binary).
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import io
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image
from test_simulation_physics import box, symmetric_pair

from drake_grasp.cli import main
from drake_grasp.reporting.report_page import (
    Bullets,
    Heading,
    Images,
    Links,
    TableBlock,
    page_html,
)
from drake_grasp.reporting.table_format import Cell, Column, Row, Table
from drake_grasp.simulation.lift_recording import LEFT_RGBA, RIGHT_RGBA

pytest_plugins = ["test_simulation_physics"]

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """The Chromium binary: $DRAKE_GRASP_CHROMIUM, else the first of CHROMIUM_NAMES on PATH."""
    named = os.environ.get("DRAKE_GRASP_CHROMIUM")
    if named:
        return shutil.which(named)
    return next((path for name in CHROMIUM_NAMES if (path := shutil.which(name))), None)


CHROMIUM = find_chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="no Chromium binary (apt-get install chromium, or run `make test` as root)",
)

PHONE = {"width": 390, "height": 700, "deviceScaleFactor": 1, "mobile": True}
# The replay must still be playing this long after the page's load event (s).
STILL_PLAYING_AFTER = 5.0


class Chromium:
    """One headless Chromium, driven over the DevTools protocol on a pipe."""

    def __init__(self, binary: str, profile: Path):
        to_browser, from_browser = os.pipe(), os.pipe()
        commands_in, replies_out = to_browser[0], from_browser[1]

        def onto_fds_3_and_4():  # in the child: the pipe ends become the fds Chromium reads
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 100) for fd in (commands_in, replies_out)]
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        flags = [
            "--headless",
            "--remote-debugging-pipe",
            f"--user-data-dir={profile}",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-extensions",
            "--disable-sync",
            "--disable-dev-shm-usage",
            "--host-resolver-rules=MAP * ~NOTFOUND",
            # Software WebGL when there is no GPU: only trusted local pages are opened.
            "--enable-unsafe-swiftshader",
            *(["--no-sandbox"] if os.geteuid() == 0 else []),  # Chromium's sandbox refuses root
        ]
        self.process = subprocess.Popen(
            [binary, *flags, "about:blank"],
            pass_fds=(3, 4),
            preexec_fn=onto_fds_3_and_4,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(commands_in)
        os.close(replies_out)
        self._write, self._read = to_browser[1], from_browser[0]
        self._buffer = b""
        self._id = 0
        self.events: list[dict] = []

    def call(self, method: str, params: dict | None = None, *, session: str | None = None):
        """Sends one command and returns its result (events read meanwhile are kept)."""
        self._id += 1
        message = {"id": self._id, "method": method, "params": params or {}}
        if session is not None:
            message["sessionId"] = session
        os.write(self._write, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + 60.0
        while True:
            reply = self._next(deadline)
            if reply is None:
                raise TimeoutError(f"Chromium did not answer {method} in 60 s")
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]
            self.events.append(reply)

    def wait_for(self, predicate, timeout: float) -> dict | None:
        """Reads events until one satisfies ``predicate`` (returned) or ``timeout`` s pass."""
        deadline = time.monotonic() + timeout
        while (event := self._next(deadline)) is not None:
            self.events.append(event)
            if predicate(event):
                return event
        return None

    def _next(self, deadline: float) -> dict | None:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._read], [], [], left)[0]:
                return None
            chunk = os.read(self._read, 1 << 20)
            if not chunk:
                raise EOFError("Chromium closed its DevTools pipe")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def close(self) -> None:
        with contextlib.suppress(OSError, EOFError, TimeoutError, RuntimeError):
            self.call("Browser.close")
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        os.close(self._write)
        os.close(self._read)


class Tab:
    """A page in its own tab, with the device metrics given, its console and its requests."""

    def __init__(self, browser: Chromium, metrics: dict):
        self.browser = browser
        target = browser.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = browser.call("Target.attachToTarget", {"targetId": target, "flatten": True})[
            "sessionId"
        ]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride", metrics)

    def call(self, method: str, params: dict | None = None):
        return self.browser.call(method, params, session=self.session)

    def open(self, path: Path) -> float:
        """Opens the file and returns the monotonic time of its load event."""
        self.call("Page.navigate", {"url": path.resolve().as_uri()})
        loaded = self.browser.wait_for(
            lambda e: e.get("sessionId") == self.session and e["method"] == "Page.loadEventFired",
            timeout=60.0,
        )
        assert loaded is not None, f"{path.name} did not load in 60 s"
        return time.monotonic()

    def pump(self, seconds: float) -> None:
        self.browser.wait_for(lambda e: False, timeout=seconds)

    def evaluate(self, expression: str):
        reply = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        assert "exceptionDetails" not in reply, (expression, reply["exceptionDetails"])
        return reply["result"].get("value")

    def screenshot(self) -> np.ndarray:
        """(H, W, 3) uint8, the viewport as drawn now."""
        data = base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"})["data"])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def _events(self, method: str) -> list[dict]:
        return [
            e["params"]
            for e in self.browser.events
            if e.get("sessionId") == self.session and e.get("method") == method
        ]

    def console_errors(self) -> list[str]:
        """Uncaught exceptions, console.error/assert calls and error log entries."""
        errors = [str(p["exceptionDetails"]) for p in self._events("Runtime.exceptionThrown")]
        errors += [
            str(p["args"])
            for p in self._events("Runtime.consoleAPICalled")
            if p["type"] in ("error", "assert")
        ]
        errors += [
            p["entry"]["text"]
            for p in self._events("Log.entryAdded")
            if p["entry"]["level"] == "error"
        ]
        return errors

    def outside_requests(self, folder: Path) -> list[str]:
        """Requested URLs that are neither data: nor a file in ``folder`` (or below it)."""
        own = folder.resolve().as_uri() + "/"
        urls = [p["request"]["url"] for p in self._events("Network.requestWillBeSent")]
        return [u for u in urls if not (u.startswith("data:") or u.startswith(own))]


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    chromium = Chromium(CHROMIUM, tmp_path_factory.mktemp("chromium_profile"))
    yield chromium
    chromium.close()


@pytest.fixture(scope="module")
def recording(box_path, panda, tmp_path_factory) -> Path:
    """A fresh ``simulate --html`` page of one held lift."""
    folder = tmp_path_factory.mktemp("recording")
    pairs = folder / "pairs.npz"
    np.savez(pairs, X_WG=symmetric_pair(box(box_path, 1.0), panda)[None])
    page = folder / "lift.html"
    argv = ["simulate", str(pairs), "--mesh", str(box_path), "--mass", "1", "--html", str(page)]
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(argv) == 0
    return page


def arm_pixels(image: np.ndarray, rgba) -> int:
    """Pixels whose dominant channel is the arm colour's (its blue or its red), by a margin."""
    rgb = image.astype(int)
    dominant = int(np.argmax(rgba[:3]))
    others = [c for c in range(3) if c != dominant]
    return int(np.sum(np.all(rgb[..., [dominant]] - rgb[..., others] > 80, axis=-1)))


def test_a_recording_draws_both_arms_and_keeps_playing_on_a_phone(browser, recording):
    tab = Tab(browser, PHONE)
    loaded = tab.open(recording)
    # Laid out at the phone's own width (without a viewport meta tag, 980 px shrunk).
    assert tab.evaluate("window.innerWidth") == PHONE["width"]
    caption = tab.evaluate(
        "(() => { const c = document.getElementById('recording-caption');"
        " const r = c.getBoundingClientRect();"
        " return {text: c.innerText, top: r.top, bottom: r.bottom}; })()"
    )
    assert "loops" in caption["text"] and "left gripper" in caption["text"]
    assert 0 <= caption["top"] < caption["bottom"] <= PHONE["height"]
    cycle = tab.evaluate("viewer.animator.duration")  # s: the episode and the held end
    assert 1.0 < cycle < 5.0

    image = tab.screenshot()  # checked below; taken while the replay plays on

    # From STILL_PLAYING_AFTER s after load, over 1.5 cycles: the animation's time, and the
    # height of the object as drawn (its frame's pose in the viewer's scene, m in W).
    tab.pump(max(0.0, loaded + STILL_PLAYING_AFTER - time.monotonic()))
    state = (
        "[viewer.animator.playing, viewer.animator.time,"
        " viewer.scene_tree.find(['drake', 'recording', 'object', 'object']).object.position.z]"
    )
    states = []
    end = time.monotonic() + 1.5 * cycle + 0.5
    while time.monotonic() < end:
        states.append(tab.evaluate(state))
        tab.pump(0.05)
    playing, times, z = (np.array(v) for v in zip(*states, strict=True))
    assert playing.all()
    assert np.any(np.diff(times) < 0), f"no new cycle began after {STILL_PLAYING_AFTER} s"
    # The replay shows the object at rest and lifted (LiftConfig's 0.1 m), again and again.
    assert z.min() < 0.01 and z.max() > 0.09, (z.min(), z.max())
    # The canvas is drawn, with each arm in its own colour.
    assert image.shape[:2] == (PHONE["height"], PHONE["width"])
    assert image.std() > 10 and len(np.unique(image.reshape(-1, 3), axis=0)) > 200
    assert arm_pixels(image, LEFT_RGBA) > 200 and arm_pixels(image, RIGHT_RGBA) > 200
    assert tab.console_errors() == []
    assert tab.outside_requests(recording.parent) == []  # meshcat.js is in the page


def demo_like_page(folder: Path, recording: Path) -> Path:
    """A report page as ``report`` writes it: headline, a wide table, a plot and links."""
    (folder / "plots").mkdir()
    (folder / "tables").mkdir()
    (folder / "html").mkdir()
    figure, axes = plt.subplots(figsize=(8.0, 5.0), dpi=150)  # 1200 x 750 px
    axes.plot([0, 0.2, 1], [0, 0.8, 1])
    axes.set_title("ROC of q_volume as a predictor of a held lift")
    figure.savefig(folder / "plots" / "roc.png")
    plt.close(figure)
    shutil.copy(recording, folder / "html" / "crate_s0_pair3.html")
    for suffix in ("md", "tex"):
        (folder / "tables" / f"table_4_3.{suffix}").write_text("table\n")

    metrics = ("fce", "gsr", "gcr", "tg")
    columns = tuple(Column(f"{m.upper()} (%)", m) for m in metrics)
    rows = [
        Row(name, (name, "crate_s0"), tuple(Cell(m, count, 80, count / 80) for m in metrics))
        for name, count in (
            ("Random pairs", 30),
            ("Farthest pairs (no single reused)", 50),
            ("Force-closure selected (DG16M)", 80),
            ("Force-closure selected, by robust margin", 79),
        )
    ]
    table = Table.build(
        "Table 4.3",
        "Pairings of the same single-arm grasps.",
        ("Generation technique", "Object"),
        columns,
        rows,
    )
    long_path = "data/antipodal_panda_hand_robotiq_2f85/crate_s0_with_a_long_file_name.h5"
    blocks = [
        Heading("drake-grasp report", 1),
        Bullets((f"1 objects, 365 candidate pairs labelled, from {long_path}.",)),
        Heading("Pairings"),
        TableBlock(
            table, (folder / "tables" / "table_4_3.md", folder / "tables" / "table_4_3.tex")
        ),
        Heading("Stability plots"),
        Images((("ROC", folder / "plots" / "roc.png"),)),
        Heading("Recordings"),
        Links((("crate_s0 pair 3", folder / "html" / "crate_s0_pair3.html", ": held"),)),
    ]
    page = folder / "index.html"
    page.write_text(page_html(blocks, folder))
    return page


# For every th and td: each word is drawn on one line (a word broken mid-word has two rects).
# Words are split at spaces and hyphens (a line may end after "Force-").
_BROKEN_WORDS = """(() => {
  const broken = [];
  for (const cell of document.querySelectorAll('th, td')) {
    const walker = document.createTreeWalker(cell, NodeFilter.SHOW_TEXT);
    for (let node = walker.nextNode(); node; node = walker.nextNode()) {
      for (const match of node.data.matchAll(/[^\\s-]+/g)) {
        const range = document.createRange();
        range.setStart(node, match.index);
        range.setEnd(node, match.index + match[0].length);
        if (range.getClientRects().length > 1) broken.push(match[0]);
      }
    }
  }
  return broken;
})()"""


def test_the_report_page_fits_a_phone(browser, recording, tmp_path):
    page = demo_like_page(tmp_path, recording)
    tab = Tab(browser, PHONE)
    tab.open(page)
    layout = tab.evaluate(
        "(() => {"
        " const wide = document.querySelector('.wide'), body = getComputedStyle(document.body);"
        " const text = document.body.clientWidth - parseFloat(body.paddingLeft)"
        "   - parseFloat(body.paddingRight);"
        " return {inner: innerWidth, page: document.documentElement.scrollWidth,"
        "   box: wide.clientWidth, table: wide.scrollWidth,"
        "   overflow: getComputedStyle(wide).overflowX,"
        "   text: text, figure: document.querySelector('figure img').getBoundingClientRect().width,"
        "   images: [...document.images].map(i => i.complete && i.naturalWidth > 0)};"
        "})()"
    )
    assert layout["inner"] == PHONE["width"]
    assert layout["page"] <= layout["inner"]  # nothing but the table box scrolls sideways
    assert layout["overflow"] == "auto" and layout["table"] > layout["box"]  # the table scrolls
    assert tab.evaluate(_BROKEN_WORDS) == []
    assert layout["figure"] >= layout["text"] - 1  # the figure takes the text's full width
    assert layout["images"] == [True]
    assert tab.console_errors() == []
    assert tab.outside_requests(tmp_path) == []
