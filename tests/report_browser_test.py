#!/usr/bin/env python3
"""The HTML report in a real browser (docs/report.md): Debian's chromium-headless-shell, driven
over the DevTools protocol on a pipe (fds 3/4, NUL-terminated JSON), with every network request
sent to a dead proxy. Fails on any console error or warning, uncaught exception, log error, or
request that is not file:/data:/blob:; checks that every plot drew (points in its data and
painted pixels on its canvas) and that the page's numbers equal the calibration JSON's.

  report_browser_test.py --ironcal build/ironcal --source . --work DIR --case real|sim|compare|refused [--screenshot PNG]
"""
import argparse
import base64
import fcntl
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

CHROMIUM = "chromium-headless-shell"
TIMEOUT_S = 60
# Per plot: opaque pixels inside its plotting area, at least. The grid lines (alpha 0.07) and the
# shaded spans (0.25) stay below ALPHA_DRAWN; points and lines are opaque.
MIN_PAINTED = 30
ALPHA_DRAWN = 100


class Failure(Exception):
    pass


class Browser:
    """chromium-headless-shell with --remote-debugging-pipe; one page session."""

    def __init__(self, exe, profile_dir):
        to_r, self.to_w = os.pipe()
        self.from_r, from_w = os.pipe()
        # The child reads commands on fd 3 and writes replies on fd 4.
        hi_r, hi_w = fcntl.fcntl(to_r, fcntl.F_DUPFD, 10), fcntl.fcntl(from_w, fcntl.F_DUPFD, 10)

        def child_fds():
            os.dup2(hi_r, 3)
            os.dup2(hi_w, 4)

        args = [exe, "--remote-debugging-pipe", "--disable-gpu", "--no-first-run", "--no-default-browser-check",
                "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>", "--user-data-dir=" + profile_dir,
                "--window-size=1400,1000", "--hide-scrollbars", "about:blank"]
        if os.geteuid() == 0:
            args.insert(1, "--no-sandbox")  # Chromium refuses to run as root with its sandbox
        self.stderr = open(os.path.join(profile_dir, "stderr.txt"), "wb")  # noise, not a verdict
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=self.stderr, stderr=self.stderr,
                                     preexec_fn=child_fds, close_fds=False)
        for fd in (to_r, from_w, hi_r, hi_w):
            os.close(fd)
        self.buf = b""
        self.next_id = 0
        self.events = []
        self.session = None

    def send(self, method, params=None, session=True):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session and self.session:
            msg["sessionId"] = self.session
        os.write(self.to_w, json.dumps(msg).encode() + b"\0")
        return self.wait(lambda m: m.get("id") == self.next_id, method)

    def read_message(self, deadline):
        while b"\0" not in self.buf:
            if time.time() > deadline:
                raise Failure("no reply from Chromium within %d s" % TIMEOUT_S)
            chunk = os.read(self.from_r, 1 << 16)
            if not chunk:
                raise Failure("Chromium closed the DevTools pipe (exit %s)" % self.proc.poll())
            self.buf += chunk
        raw, self.buf = self.buf.split(b"\0", 1)
        return json.loads(raw)

    def wait(self, predicate, what):
        deadline = time.time() + TIMEOUT_S
        while True:
            m = self.read_message(deadline)
            if predicate(m):
                if "error" in m:
                    raise Failure("%s: %s" % (what, m["error"]))
                return m
            if "method" in m:
                self.events.append(m)

    def open_page(self):
        target = self.send("Target.createTarget", {"url": "about:blank"}, session=False)["result"]["targetId"]
        self.session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True},
                                 session=False)["result"]["sessionId"]
        for domain in ("Runtime", "Log", "Network", "Page"):
            self.send(domain + ".enable")
        self.send("Emulation.setDeviceMetricsOverride", {"width": 1400, "height": 1000, "deviceScaleFactor": 1, "mobile": False})

    def load(self, path):
        if not os.path.isfile(path):
            raise Failure("no page at " + path)
        self.send("Page.navigate", {"url": "file://" + os.path.abspath(path)})
        deadline = time.time() + TIMEOUT_S
        while self.evaluate("document.body && document.body.dataset.ready") != "1":
            if time.time() > deadline:
                raise Failure("the page's script did not finish within %d s" % TIMEOUT_S)
            time.sleep(0.1)

    def evaluate(self, expression):
        r = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True})["result"]
        if "exceptionDetails" in r:
            raise Failure("evaluating %r: %s" % (expression[:60], r["exceptionDetails"].get("text")))
        return r["result"].get("value")

    def screenshot(self, path):
        height = self.evaluate("document.documentElement.scrollHeight")
        self.send("Emulation.setDeviceMetricsOverride", {"width": 1400, "height": int(height), "deviceScaleFactor": 1, "mobile": False})
        png = self.send("Page.captureScreenshot", {"format": "png"})["result"]["data"]
        with open(path, "wb") as f:
            f.write(base64.b64decode(png))

    def close(self):
        try:
            self.send("Browser.close", session=False)
        except Failure:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.stderr.close()


def page_problems(events):
    """Console errors and warnings, exceptions, log errors, requests beyond file:/data:/blob:."""
    problems = []
    for e in events:
        m, p = e["method"], e.get("params", {})
        if m == "Runtime.exceptionThrown":
            problems.append("exception: " + json.dumps(p.get("exceptionDetails", {}))[:300])
        elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "warning", "assert"):
            problems.append("console %s: %s" % (p["type"], json.dumps(p.get("args"))[:300]))
        elif m == "Log.entryAdded" and p["entry"].get("level") in ("error", "warning"):
            problems.append("log %s: %s %s" % (p["entry"]["level"], p["entry"].get("text"), p["entry"].get("url", "")))
        elif m == "Network.requestWillBeSent":
            url = p["request"]["url"]
            if not url.startswith(("file:", "data:", "blob:")):
                problems.append("network request: " + url)
        elif m == "Network.loadingFailed":
            problems.append("failed request: %s %s" % (p.get("requestId"), p.get("errorText")))
    return problems


# Each registered plot: its points and the painted pixels inside its plotting area.
PLOTS_JS = """JSON.stringify({
  figures: Array.from(document.querySelectorAll('[data-figure]')).map(f => ({
    figure: f.dataset.figure, plots: f.querySelectorAll('.uplot').length})),
  plots: window.ironcalPlots.map(p => {
    const c = p.canvas, ctx = c.getContext('2d'), b = p.bbox || {left: 0, top: 0, width: c.width, height: c.height};
    const img = b.width > 0 && b.height > 0 ? ctx.getImageData(b.left, b.top, b.width, b.height).data : [];
    let painted = 0;
    for (let i = 3; i < img.length; i += 4) if (img[i] > %d) painted++;
    const box = c.getBoundingClientRect();
    return {title: p.title, points: p.points, painted: painted, width: box.width, height: box.height};
  })})""" % ALPHA_DRAWN


def check_plots(browser, expect_figures):
    got = json.loads(browser.evaluate(PLOTS_JS))
    errors = []
    for f in got["figures"]:
        if f["plots"] == 0:
            errors.append("figure %s has no plot" % f["figure"])
    figures = {f["figure"] for f in got["figures"]}
    for name in expect_figures:
        if name not in figures:
            errors.append("figure %s missing" % name)
    if not got["plots"]:
        errors.append("no plot registered")
    for p in got["plots"]:
        if p["points"] <= 0:
            errors.append("plot %r has no data points" % p["title"])
        if p["painted"] < MIN_PAINTED or p["width"] <= 0 or p["height"] <= 0:
            errors.append("plot %r did not draw (%d painted pixels, %gx%g)" % (p["title"], p["painted"], p["width"], p["height"]))
    return got["plots"], errors


def page_numbers(browser, table_id):
    """The data-value of each cell of a matrix table, rows of cells."""
    js = """JSON.stringify(Array.from(document.querySelectorAll('#%s tr')).map(r =>
        Array.from(r.querySelectorAll('td')).map(td => [Number(td.dataset.value), td.textContent])))""" % table_id
    return json.loads(browser.evaluate(js))


def compare_S(browser, table_id, S, what, tolerance=0.0):
    """The page's S against a calibration JSON's: the exact value, and the text as %.6f."""
    errors = []
    cells = page_numbers(browser, table_id)
    if len(cells) != 3 or any(len(r) != 4 for r in cells):
        return ["%s: the page's S table is %s, not 3×4" % (what, [len(r) for r in cells])]
    for i in range(3):
        for j in range(4):
            value, text = cells[i][j]
            if abs(value - S[i][j]) > tolerance * max(1.0, abs(S[i][j])):
                errors.append("%s: S[%d][%d] on the page %r, in the JSON %r" % (what, i, j, value, S[i][j]))
            if text.strip() != ("% .6f" % S[i][j]).strip():
                errors.append("%s: S[%d][%d] shown as %r, the JSON's is %.6f" % (what, i, j, text, S[i][j]))
    return errors


def element_value(browser, element_id):
    return browser.evaluate("(e => e ? Number(e.dataset.value) : null)(document.getElementById(%s))" % json.dumps(element_id))


def compare_scalars(browser, cal, prefix, what):
    errors = []
    pairs = [("heading0", cal.get("initial_heading_deg")), ("inclination", cal.get("inclination_deg"))]
    for tilt, v in cal.get("predicted_heading_error_deg", {}).items():
        pairs.append(("predicted-" + tilt, v))
    for i, v in enumerate(cal.get("gyro_bias_rad_s", [])):
        pairs.append(("gyro-bias-%d" % i, v))
    for name, expected in pairs:
        if expected is None:
            continue
        got = element_value(browser, prefix + name)
        if got is None or abs(got - expected) > 1e-9 * max(1.0, abs(expected)):
            errors.append("%s: %s on the page %r, in the JSON %r" % (what, name, got, expected))
    return errors


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        raise Failure("%s: exit %d: %s" % (" ".join(cmd), r.returncode, r.stderr.strip()))
    return r


def load_and_check(browser, html, figures):
    browser.events.clear()
    browser.load(html)
    time.sleep(0.3)  # late console messages and requests
    browser.evaluate("1")
    plots, errors = check_plots(browser, figures)
    return plots, errors + page_problems(browser.events)


REPORT_FIGURES = ("sphere", "coverage", "field", "heading")


def case_report(args, browser, log, extra_flags, name, expect_truth):
    cal_path = os.path.join(args.work, name + ".cal.json")
    html = os.path.join(args.work, name + ".html")
    run([args.ironcal, "calibrate", log, "-o", cal_path] + extra_flags)
    run([args.ironcal, "report", log, "-o", html] + extra_flags)
    cal = json.load(open(cal_path))
    plots, errors = load_and_check(browser, html, REPORT_FIGURES)
    errors += compare_S(browser, "S", cal["S"], name)
    errors += compare_scalars(browser, cal, "", name)
    titles = [p["title"] for p in plots]
    if expect_truth and not browser.evaluate("JSON.parse(document.getElementById('report-data').textContent).runs[0].heading.truth !== null"):
        errors.append("%s: the log has ground truth but the heading plot does not show it" % name)
    print("%s: %d plots drew (%s); %d bytes" % (name, len(plots), ", ".join(titles), os.path.getsize(html)))
    if args.screenshot:
        browser.screenshot(args.screenshot)
        print("screenshot: " + args.screenshot)
    # The same page from the calibration file.
    html_cal = os.path.join(args.work, name + ".from-cal.html")
    run([args.ironcal, "report", log, "--cal", cal_path, "-o", html_cal])
    _, errs = load_and_check(browser, html_cal, REPORT_FIGURES)
    errors += errs + compare_S(browser, "S", cal["S"], name + " --cal") + compare_scalars(browser, cal, "", name + " --cal")
    return errors


def case_compare(args, browser, log):
    html = os.path.join(args.work, "compare.html")
    run([args.ironcal, "compare", log, "--html", html])
    plots, errors = load_and_check(browser, html, ("sphere-cal", "field-compare", "heading-compare"))
    methods = json.loads(browser.evaluate(
        "JSON.stringify(Array.from(document.querySelectorAll('section.method')).map(s => s.id))"))
    for m in ("refined", "ekf14", "kf12", "ellipsoid", "sphere"):
        if "method-" + m not in methods:
            errors.append("compare: no section for " + m)
    cal_path = os.path.join(args.work, "compare.refined.json")
    run([args.ironcal, "calibrate", log, "-o", cal_path])
    errors += compare_S(browser, "refined-S", json.load(open(cal_path))["S"], "compare refined")
    print("compare: %d plots drew, methods %s; %d bytes" % (len(plots), ", ".join(methods), os.path.getsize(html)))
    return errors


REFUSED_FIGURES = ("raw-sphere", "raw-field", "gyro", "attitude")


def case_refused(args, browser):
    """A log calibrate refuses (two level turns, no tilt): the page is written, exit 3, and shows
    the reason calibrate gives."""
    log = os.path.join(args.work, "level.csv")
    run([args.ironcal, "simulate", "--seed", "3", "--tilt", "0", "-o", log])
    html = os.path.join(args.work, "refused.html")
    r = subprocess.run([args.ironcal, "report", log, "-o", html], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 3:
        return ["refused: report exited %d, not 3: %s" % (r.returncode, r.stderr.strip())]
    plots, errors = load_and_check(browser, html, REFUSED_FIGURES)
    reason = r.stderr.strip().split("cannot calibrate: ", 1)[-1]
    shown = browser.evaluate("document.getElementById('refusal').textContent")
    if shown != reason:
        errors.append("refused: the page says %r, report said %r" % (shown, reason))
    print("refused: %d plots drew (%s); %d bytes" % (len(plots), ", ".join(p["title"] for p in plots), os.path.getsize(html)))
    if args.screenshot:
        browser.screenshot(args.screenshot)
    return errors


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ironcal", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--case", choices=("real", "sim", "compare", "refused"), required=True)
    ap.add_argument("--screenshot")
    ap.add_argument("--log", help="real case: this log instead of the shipped excerpt (a held-out check)")
    args = ap.parse_args()
    exe = shutil.which(CHROMIUM)
    if not exe:
        print("FAIL: %s not found: `make setup` installs it (Debian package chromium-headless-shell)" % CHROMIUM)
        return 1
    os.makedirs(args.work, exist_ok=True)
    profile = tempfile.mkdtemp(prefix="ironcal_chromium_")
    browser = None
    try:
        browser = Browser(exe, profile)
        browser.send("Browser.getVersion", session=False)
        browser.open_page()
        if args.case == "real":
            log = args.log or os.path.join(args.source, "tests/data/broad01_excerpt.csv")
            name = os.path.splitext(os.path.basename(log))[0]
            errors = case_report(args, browser, log, [], name, name.startswith("broad") or bool(args.log and "broad" in log))
        elif args.case == "sim":
            log = os.path.join(args.work, "sim.csv")
            run([args.ironcal, "simulate", "--seed", "3", "--magnet", "70,80,0.05,0,0", "-o", log])
            errors = case_report(args, browser, log, ["--no-split"], "simulated", False)
        elif args.case == "refused":
            errors = case_refused(args, browser)
        else:
            log = os.path.join(args.work, "sim_compare.csv")
            run([args.ironcal, "simulate", "--seed", "5", "-o", log])
            errors = case_compare(args, browser, log)
    except Failure as e:
        errors = [str(e)]
    finally:
        if browser:
            browser.close()
        shutil.rmtree(profile, ignore_errors=True)
    for e in errors:
        print("FAIL: " + e)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
