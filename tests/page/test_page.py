"""The operator's page (web/, docs/service.md) in a real browser: Debian's headless Chromium driven by Selenium
(python3-selenium, chromium-driver) against a real dishmotiond on a free loopback port, each with a temporary
state directory and browser profile, stopped by their pids. The tests read what the page shows (its DOM) and
what its plots hold (their data), never pixels, and compare them with the service's own status and record.

DISHMOTION_SCREENSHOT=FILE also saves the focus-change screenshot there (docs/images/operator-page.png is made
so: scripts/screenshot.sh)."""

import contextlib
import json
import os
import re
import threading
import subprocess
import sys
import time
import urllib.parse
import urllib.error
import urllib.request

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "service"))
from test_dishmotiond import Daemon, axes_mm, ready  # noqa: E402  (the service tests' helper)

from selenium import webdriver  # noqa: E402
from selenium.common.exceptions import TimeoutException  # noqa: E402
from selenium.webdriver.chrome.options import Options  # noqa: E402
from selenium.webdriver.chrome.service import Service as DriverService  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")
CHROMEDRIVER = os.environ.get("CHROMEDRIVER", "/usr/bin/chromedriver")
DIGITS = {"position": 3, "error": 4}  # the page's displayed precision (web/app.js DIGITS)


class Browser:
    """Headless Chromium with its own profile, no network but the loopback (every other name fails to
    resolve; no background services), its console kept."""

    def __init__(self, tmp, extra=()):
        opts = Options()
        opts.binary_location = CHROMIUM
        for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                  "--window-size=1500,2200", f"--user-data-dir={tmp}/chromium", "--no-first-run",
                  "--no-default-browser-check", "--disable-extensions", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--disable-default-apps", "--no-pings",
                  "--disable-domain-reliability", "--disable-client-side-phishing-detection",
                  "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1", *extra):
            opts.add_argument(a)
        opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        # Selenium 4.8 (Debian 12) names the log file log_path.
        self.service = DriverService(CHROMEDRIVER, log_path=os.path.join(str(tmp), "chromedriver.log"))
        self.driver = webdriver.Chrome(service=self.service, options=opts)
        self.driver.set_page_load_timeout(30)
        self.driver.set_script_timeout(30)

    def quit(self):
        try:
            self.driver.quit()
        finally:
            # chromedriver by its pid, whatever quit() did.
            p = getattr(self.service, "process", None)
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(timeout=10)

    def open(self, url):
        self.driver.get(url)
        self.until(lambda d: d.execute_script("return !!window.dishmotionPage"), "the page's start")
        self.until(lambda d: d.find_element(By.ID, "link").text == "live", "the stream")

    def until(self, pred, what, timeout=30):
        try:
            return WebDriverWait(self.driver, timeout, poll_frequency=0.05).until(pred)
        except TimeoutException:
            raise AssertionError(f"timed out waiting for {what}; console: {self.console()}")

    def text(self, element_id):
        return self.driver.find_element(By.ID, element_id).text

    def console(self):
        return self.driver.get_log("browser")

    def js(self, script, *args):
        return self.driver.execute_script(script, *args)

    def click(self, element_id):
        self.driver.find_element(By.ID, element_id).click()

    def give_token(self, token):
        """Answers the page's token dialog."""
        self.until(lambda d: d.find_element(By.ID, "token-dialog").get_attribute("open") is not None,
                   "the token dialog")
        box = self.driver.find_element(By.ID, "token-input")
        box.send_keys(token)
        self.click("token-ok")

    def axis_cells(self, axis):
        row = self.driver.find_element(By.CSS_SELECTOR, f"#axes-body tr[data-axis='{axis}']")
        return {c: row.find_element(By.CSS_SELECTOR, "td." + c).text
                for c in ("demand", "actual", "error", "speed", "current", "temperature", "switches", "drive")}


@contextlib.contextmanager
def running(tmp, scale=20, extra=()):
    """A service and a browser on its page; both stopped by their pids at the end, also on a failure."""
    d = Daemon(tmp, scale=scale, extra=extra)
    b = None
    try:
        b = Browser(tmp)
        b.open(d.url + "/")
        yield d, b
    finally:
        if b is not None:
            b.quit()
        d.stop()


@pytest.fixture
def page(tmp_path):
    with running(tmp_path) as p:
        yield p


def severe(entries):
    return [e for e in entries if e.get("level") == "SEVERE"]


def test_the_page_is_served_with_its_policy_and_loads_with_no_console_error(page, tmp_path):
    d, b = page
    with urllib.request.urlopen(d.url + "/", timeout=10) as r:
        html = r.read().decode()
        csp = r.headers["Content-Security-Policy"]
        assert r.headers["Content-Type"].startswith("text/html")
        assert r.headers["X-Content-Type-Options"] == "nosniff"
    # Only its own scripts and styles: nothing inline, nothing from elsewhere.
    assert "script-src 'self'" in csp and "default-src 'none'" in csp and "unsafe" not in csp, csp
    scripts = re.findall(r"<script\b[^>]*>", html)
    assert scripts and all('src="' in s and "//" not in s for s in scripts), scripts
    assert re.findall(r"<script\b[^>]*>(.*?)</script>", html, re.S) == [""] * len(scripts), "inline script"
    assert not re.search(r"\son[a-z]+\s*=", html), "inline event handlers"
    assert not re.search(r"\sstyle\s*=", html), "inline styles"
    # The API answers carry the same policy.
    with urllib.request.urlopen(d.url + "/api/v1/status", timeout=10) as r:
        assert r.headers["Content-Security-Policy"] == csp
    # Every file the page loads comes from the service (no internet here: it could not load otherwise).
    for path in ("/app.js", "/app.css", "/vendor/uPlot.iife.min.js", "/vendor/uPlot.min.css"):
        with urllib.request.urlopen(d.url + path, timeout=10) as r:
            assert r.status == 200 and len(r.read()) > 1000, path
    b.until(lambda _: b.text("summary-state") == "STANDBY", "the state")
    assert b.text("positioner").startswith("Medicina"), b.text("positioner")
    rows = b.driver.find_elements(By.CSS_SELECTOR, "#axes-body tr")
    assert [r.get_attribute("data-axis") for r in rows] == [a["name"] for a in d.get("/api/v1/axes")]
    time.sleep(1.0)  # samples and a status poll or two
    assert severe(b.console()) == []


def test_after_setup_the_page_shows_ready_and_the_status_axis_values(page):
    d, b = page
    ready(d)  # set_elevation 45, enable, setup KQW: through the API, not the page
    b.until(lambda _: b.text("motion-state") == "READY", "READY on the page")
    assert b.text("summary-state") == "ENABLED"
    b.until(lambda _: b.text("receiver") == "KQW", "the receiver")
    assert b.text("elevation") == "45.00°"
    time.sleep(0.5)  # at rest: the next samples hold the same values
    status = d.get("/api/v1/status")
    for a in status["axes"]:
        cells = b.axis_cells(a["name"])
        for key, cell, digits in (("actual_mm", "actual", DIGITS["position"]),
                                  ("demand_mm", "demand", DIGITS["position"]),
                                  ("error_mm", "error", DIGITS["error"])):
            shown = float(cells[cell])
            # To the displayed precision (one unit of the last digit for a value on a rounding edge).
            assert abs(shown - a[key]) <= 10 ** -digits + 1e-9, (a["name"], key, cells[cell], a[key])
        assert cells["drive"] == a["drive_status"]
    # The pose table gives the status's pose to its precision.
    pose = status["pose"]
    text = b.text("pose-values")
    assert f"{pose['z_mm']:.3f} mm" in text and f"{pose['theta_x_deg']:.4f}°" in text, text
    assert severe(b.console()) == []


def test_the_stop_button_stops_the_motion(tmp_path):
    with running(tmp_path, scale=5) as (d, b):
        s = ready(d)
        # The token first (a harmless command from the page), so that the stop below goes at once.
        b.click("tracking-on")
        b.give_token(d.token)
        b.until(lambda _: re.search(r"#\d+ elevation_tracking on=true: (accepted|done)", b.text("answers")),
                "the token's first use")
        # A long move: YP by 300 mm at 8 mm/s (37 s of the service's clock, 7 s here).
        start = axes_mm(s)["YP"]
        d.command("move", YP_mm=start - 300.0)
        d.wait(lambda s: s["moving"], what="moving")
        b.click("stop")
        s = d.wait(lambda s: not s["moving"] and s["motion_state"] != "STOPPING", what="at rest", timeout_s=60)
        assert abs(axes_mm(s)["YP"] - (start - 300.0)) > 50.0, "the move went on to its end"
        rows = d.db().execute("SELECT command, front, answer FROM commands WHERE command = 'stop'").fetchall()
        assert rows == [("stop", "http", "accepted")], rows
        # The page shows the answer, then the completion.
        b.until(lambda _: re.search(r"#\d+ stop: done", b.text("answers")), "the stop's completion")
        assert severe(b.console()) == []


def test_an_injected_fault_appears_with_its_axis(page):
    d, b = page
    ready(d)
    d.command("simulate_fault", axis="AZ2", kind="drive_fault", on=True)
    b.until(lambda _: b.text("summary-state") == "FAULT", "FAULT")
    shown = b.until(lambda _: b.js("const li = document.querySelector(\"#faults li[data-name='drive_fault']\");"
                                   "return li && [li.dataset.axis, li.textContent];"), "the fault")
    assert shown[0] == "AZ2" and "AZ2: drive fault" in shown[1], shown
    status = d.get("/api/v1/status")
    assert "drive_fault" in status["faults"]
    assert {"name": "drive_fault", "axis": "AZ2", "text": "AZ2: drive fault"} in status["fault_details"]
    # The drive's status in the axis row, and the event in the list.
    b.until(lambda _: b.axis_cells("AZ2")["drive"] == "fault", "the drive's status")
    b.until(lambda _: "AZ2: drive fault" in b.text("events"), "the fault event")


def test_the_plots_receive_the_stream_and_stay_bounded(page):
    d, b = page
    ready(d)
    d.command("move", AZ1_mm=axes_mm(d.get("/api/v1/status"))["AZ1"] + 5.0)
    n0 = b.js("return window.dishmotionPage.live.charts.position.data[0].length")
    b.until(lambda _: b.js("return window.dishmotionPage.live.charts.position.data[0].length") > n0 + 20,
            "samples in the plot")
    names = [a["name"] for a in d.get("/api/v1/axes")]
    for key in ("position", "error", "current", "temperature"):
        data = b.js(f"return window.dishmotionPage.live.charts['{key}'].data.map(a => Array.from(a))")
        assert len(data) == len(names) + 1, key
        assert all(len(s) == len(data[0]) for s in data), key
        assert all(t1 > t0 for t0, t1 in zip(data[0], data[0][1:])), "times increase"
    d.wait(lambda s: not s["moving"], what="at rest")
    time.sleep(1.0)
    s = d.get("/api/v1/status")
    data = b.js("return window.dishmotionPage.live.charts.position.data.map(a => Array.from(a.slice(-1)))")
    # The last sample plotted is the service's, to the micrometre (at rest; its time within the half second
    # of real time, 10 s of this clock, that a loaded machine may take to draw).
    assert abs(data[0][0] - s["time"]) < 10.0, (data[0][0], s["time"])
    for i, a in enumerate(s["axes"]):
        assert abs(data[i + 1][0] - a["actual_mm"]) < 1e-3, (a["name"], data[i + 1][0], a["actual_mm"])
    # Bounded: the clock runs 20× here, so the stream brings 200 samples a second; after the window (300 s of
    # the service's clock) the plots hold exactly the window and no more.
    capacity = b.js("return window.dishmotionPage.live.rings.position.capacity")
    assert capacity == 3000
    b.until(lambda _: b.js("return window.dishmotionPage.live.charts.position.data[0].length") == capacity,
            "a full window", timeout=60)
    nodes = b.js("return document.getElementsByTagName('*').length")
    time.sleep(2.0)
    assert b.js("return window.dishmotionPage.live.charts.position.data[0].length") == capacity
    # The page itself does not grow either (the events and answers lists are bounded too).
    assert b.js("return document.getElementsByTagName('*').length") <= nodes + 5
    assert b.js("return window.dishmotionPage.samples") > capacity
    assert len(b.driver.find_elements(By.CSS_SELECTOR, "#events li")) <= 200
    assert severe(b.console()) == []


def test_history_plots_the_record(page):
    d, b = page
    ready(d)
    time.sleep(1.0)
    t = d.get("/api/v1/status")["time"]
    iso = lambda x: time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(x))  # noqa: E731
    b.js("document.getElementById('history-from').value = arguments[0];"
         "document.getElementById('history-to').value = arguments[1];", iso(t - 120), iso(t + 1))
    b.click("history-load")
    b.until(lambda _: "samples" in b.text("history-note"), "the history")
    data = b.js("return window.dishmotionPage.history.charts.position.data.map(a => Array.from(a))")
    # The record's rows for the request the page made (its range, its decimation).
    url = b.js("return window.dishmotionPage.history.url")
    assert "interval_s=" in url, url
    rows, page = [], d.get(url)
    while True:  # the record's pages, followed to the end of the range
        rows += page["rows"]
        if page["next"] is None:
            break
        page = d.get(url + "&after=" + urllib.parse.quote(page["next"]))
    times = sorted({r["time"] for r in rows})
    assert len(data[0]) == len(times) and len(times) > 100, (len(data[0]), len(times))
    assert abs(data[0][-1] - times[-1]) < 1e-6
    last = {r["axis"]: r["actual_mm"] for r in rows if r["time"] == times[-1]}
    names = [a["name"] for a in d.get("/api/v1/axes")]
    for i, n in enumerate(names):
        assert abs(data[i + 1][-1] - last[n]) < 1e-9, n


def test_without_the_token_the_page_commands_nothing_and_keeps_no_token(page):
    d, b = page
    ready(d)
    n0 = d.db().execute("SELECT COUNT(*) FROM commands").fetchone()[0]
    # No token: cancelled at the question.
    b.click("stop")
    b.until(lambda drv: drv.find_element(By.ID, "token-dialog").get_attribute("open") is not None, "the question")
    b.click("token-cancel")
    b.until(lambda _: "stop: not sent (no token)" in b.text("answers"), "the refusal")
    # A wrong token: the service refuses it (401), and the page forgets it.
    b.driver.find_element(By.CSS_SELECTOR, "button[data-command='park']").click()
    b.give_token("0" * 32)
    b.until(lambda _: "park: refused, the token is not valid" in b.text("answers"), "the 401")
    assert d.db().execute("SELECT COUNT(*) FROM commands").fetchone()[0] == n0, "a command reached the service"
    assert d.get("/api/v1/status")["motion_state"] == "READY"
    # With the right token: stored nowhere but the tab's memory.
    b.driver.find_element(By.CSS_SELECTOR, "button[data-command='park']").click()
    b.give_token(d.token)
    b.until(lambda _: re.search(r"#\d+ park: (accepted|done)", b.text("answers")), "the park")
    store = b.js("return [localStorage.length, sessionStorage.length, document.cookie, location.href]")
    assert store[:3] == [0, 0, ""] and d.token not in store[3], store
    assert d.token not in b.driver.page_source
    # A second command does not ask again.
    b.click("stop")
    b.until(lambda _: re.search(r"#\d+ stop: (accepted|done)", b.text("answers")), "the second command")


def test_values_are_shown_as_text_never_as_html(page):
    d, b = page
    evil = "<img src=x onerror=window.pwned=1>"
    # A receiver of that name (as a tampered page or a hostile configuration would give): the service's
    # answer quotes it, and the page shows the quote as text.
    b.js("const o = document.createElement('option'); o.value = arguments[0]; o.textContent = 'x';"
         "const s = document.getElementById('setup-receiver'); s.append(o); s.value = arguments[0];", evil)
    b.click("setup")
    b.give_token(d.token)
    b.until(lambda _: f"no receiver '{evil}'" in b.text("answers"), "the service's answer on the page")
    assert b.js("return document.querySelectorAll('img').length") == 0
    assert b.js("return window.pwned === undefined")
    # A rejection event quoting a client's values (a stroke), shown as text in the event list.
    a = d.command("move", expect="rejected", AZ1_mm=500.0)
    b.until(lambda _: f"move from http (127.0.0.1) rejected: {a['reason']}" in b.text("events"),
            "the rejection event on the page")
    # A value the page's own fields cannot read: refused on the page, nothing sent.
    n0 = d.db().execute("SELECT COUNT(*) FROM commands").fetchone()[0]
    b.js("document.getElementById('elevation-deg').value = ''")
    b.click("set-elevation")
    b.until(lambda _: "elevation: '' is not a number" in b.text("answers"), "the page's refusal")
    assert d.db().execute("SELECT COUNT(*) FROM commands").fetchone()[0] == n0
    # The one error in the console: the browser's note of the 400 above.
    assert [m for m in severe(b.console()) if "status of 400" not in m["message"]] == []


def test_a_focus_change_from_the_page_shows_the_transfer(tmp_path):
    with running(tmp_path, scale=5) as (d, b):
        ready(d)
        b.driver.find_element(By.CSS_SELECTOR, "#fc-to option[value='primary']").click()
        b.driver.find_element(By.CSS_SELECTOR, "#fc-receiver option[value='XXP']").click()
        b.click("focus-change")
        # The elevation kept fresh, as the antenna's mount does (a focus change to a receiver needs it): on a
        # loaded machine the browser's steps can take many seconds of the 5× clock.
        stop = threading.Event()

        def mount():
            while not stop.is_set():
                d.command("set_elevation", elevation_deg=45.0)
                stop.wait(0.5)

        sender = threading.Thread(target=mount, daemon=True)
        sender.start()
        try:
            b.give_token(d.token)
            b.until(lambda _: re.search(r"#\d+ focus_change .*: (accepted|done|rejected)", b.text("answers")),
                    "the answer")
        finally:
            stop.set()
            sender.join(timeout=10)
        assert "rejected" not in b.text("answers"), b.text("answers")
        b.until(lambda _: b.text("motion-state") == "TRANSFER_TO_PRIMARY", "the transfer on the page")
        # Part of the way: the receivers' carriage moving (the screenshot of docs/images/operator-page.png).
        time.sleep(4.0)
        shot = os.environ.get("DISHMOTION_SCREENSHOT") or str(tmp_path / "operator-page.png")
        b.driver.set_window_size(1500, 1400)  # the live part of the page
        b.driver.save_screenshot(shot)
        assert os.path.getsize(shot) > 10000
        s = d.wait(lambda s: s["motion_state"] == "READY" and s["receiver"] == "XXP", what="XXP", timeout_s=120)
        b.until(lambda _: b.text("receiver") == "XXP" and b.text("motion-state") == "READY", "XXP on the page")
        yp = next(a for a in s["axes"] if a["name"] == "YP")
        assert abs(float(b.axis_cells("YP")["actual"]) - yp["actual_mm"]) <= 1e-3
        b.until(lambda _: re.search(r"#\d+ focus_change .*: done", b.text("answers")), "the completion")
        assert severe(b.console()) == []


def test_the_xy_mount_page_draws_the_reachable_sky_and_points(tmp_path):
    with running(tmp_path, extra=("--preset", "rpa")) as (d, b):
        sky = d.get("/api/v1/sky")
        assert len(sky["reachable"]) == sky["az_count"] * sky["el_count"]
        assert 0 < sky["reachable_fraction"] < 1 and len(sky["keyholes"]) == 2
        assert {round(k["azimuth_deg"]) for k in sky["keyholes"]} == {90, 270}  # the RPA is XYEW
        assert b.text("diagram-title").startswith("Direction on the sky")
        # The unreachable cells are drawn (one path), and the subreflector's controls are hidden.
        assert b.js("return document.querySelectorAll('#diagram path').length") >= 3
        assert not b.driver.find_element(By.ID, "setup").is_displayed()
        d.command("enable")
        d.wait(lambda s: s["summary_state"] == "ENABLED", what="ENABLED")
        for eid, v in (("point-az", "200"), ("point-el", "50")):
            box = b.driver.find_element(By.ID, eid)
            box.clear()
            box.send_keys(v)
        b.click("point")
        b.give_token(d.token)
        s = d.wait(lambda s: s["motion_state"] == "READY" and not s["moving"], what="pointed", timeout_s=120)
        assert abs(s["pose"]["azimuth_deg"] - 200) < 0.01 and abs(s["pose"]["elevation_deg"] - 50) < 0.01
        b.until(lambda _: f"{s['pose']['elevation_deg']:.4f}°" in b.text("pose-values"), "the direction")
        # Below the elevation limit: refused with the value and the limit, shown on the page.
        box = b.driver.find_element(By.ID, "point-el")
        box.clear()
        box.send_keys("3")
        b.click("point")
        b.until(lambda _: "point az_deg=200 el_deg=3: rejected [reach]" in b.text("answers"), "the refusal")
        assert severe(b.console()) == []


def websocket_upgrade(host, port, headers):
    """A WebSocket upgrade of /api/v1/stream on a raw socket: (HTTP status, body)."""
    import socket
    with socket.create_connection((host, port), timeout=10) as c:
        c.sendall((f"GET /api/v1/stream HTTP/1.1\r\nHost: {host}:{port}\r\nConnection: Upgrade\r\n"
                   "Upgrade: websocket\r\nSec-WebSocket-Version: 13\r\n"
                   f"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n{headers}\r\n").encode())
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = c.recv(4096)
            if not chunk:
                break
            data += chunk
        head, _, body = data.partition(b"\r\n\r\n")
        status = int(head.split()[1])
        if status != 101:
            length = int(re.search(rb"Content-Length: (\d+)", head, re.I).group(1))
            while len(body) < length:
                chunk = c.recv(4096)
                if not chunk:
                    break
                body += chunk
        return status, body.decode(errors="replace")


def test_with_require_token_the_page_and_its_stream_need_the_token(tmp_path):
    """--require-token (as off loopback): the page's files are public, the API and the stream need the token;
    the page asks for it once and then reads and streams. And a page of another origin cannot open the
    stream, token or not."""
    d = Daemon(tmp_path, scale=20, extra=("--require-token",))
    b = None
    try:
        with urllib.request.urlopen(d.url + "/", timeout=10) as r:
            assert r.status == 200
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(d.url + "/api/v1/status", timeout=10)
        assert e.value.code == 401
        b = Browser(tmp_path)
        b.driver.get(d.url + "/")
        b.give_token(d.token)
        b.until(lambda _: b.text("link") == "live", "the stream with the token")
        b.until(lambda _: b.text("summary-state") == "STANDBY", "the state")
        n = b.js("return window.dishmotionPage.samples")
        b.until(lambda _: b.js("return window.dishmotionPage.samples") > n + 5, "samples")
        assert b.js("return [localStorage.length, sessionStorage.length, document.cookie]") == [0, 0, ""]
        # The stream without the token, and from another origin with it: refused before any message.
        host, port = d.url[len("http://"):].split(":")
        for extra, code, why in (("", 401, "needs the token"),
                                 ("Sec-WebSocket-Protocol: dishmotion, bearer.0123456789abcdef0123\r\n", 401,
                                  "needs the token"),
                                 (f"Origin: http://evil.example\r\nAuthorization: Bearer {d.token}\r\n", 403,
                                  "another origin")):
            status, body = websocket_upgrade(host, int(port), extra)
            err = json.loads(body)
            assert status == code and err["code"] == ("origin" if code == 403 else "token"), (status, body)
            assert why in err["reason"], (status, body)
        # With the token as the page sends it (the subprotocol), from the page's origin: 101.
        status, _ = websocket_upgrade(host, int(port), f"Origin: {d.url}\r\n"
                                      f"Sec-WebSocket-Protocol: dishmotion, bearer.{d.token}\r\n")
        assert status == 101
        # The page's one 401 (before it had the token) is the only error in its console.
        assert [m for m in severe(b.console()) if "401" not in m.get("message", "")] == []
    finally:
        if b is not None:
            b.quit()
        d.stop()
