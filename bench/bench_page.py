"""The operator's page under its stream (issue 12: the plots keep up at 10 Hz for seven axes without the page
growing): headless Chromium (software rendering, no GPU) on a real dishmotiond, the Medicina positioner's seven
axes moving, at the nominal telemetry rate (10 Hz, the clock at 1×) and at 20× it (the clock at 20×). Measures
what the page received against what the service sent, the time each redraw takes and its share of the tab's
time (the baseline in the same run: the wall clock), the JavaScript heap and the DOM node count at the start
and the end of each phase (after the plots' five-minute window is full, where it applies).
Usage: PYTHONPATH=BUILD/python DISHMOTIOND=... bench_page.py [--seconds S]."""

import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "page"))
os.environ.setdefault("DISHMOTION_SOURCE_DIR", os.path.join(os.path.dirname(__file__), ".."))
from test_page import Browser  # noqa: E402  (headless Chromium on the loopback only)
from test_dishmotiond import Daemon, axes_mm, ready  # noqa: E402


def phase(tmp, scale, seconds):
    d = Daemon(tmp, scale=scale)
    b = None
    try:
        b = Browser(tmp, extra=("--js-flags=--expose-gc",))  # the heap measured after a collection
        b.open(d.url + "/")
        ready(d)
        # Keep the axes moving: a beam switch (the Z axes) for the whole phase.
        d.command("beam_switch", throw_deg=0.05, about="x", dwell_s=2.0, cycles=1000)
        if scale > 1:  # fill the plots' window first: the page's size once it is full is what must not grow
            b.until(lambda _: b.js("return window.dishmotionPage.live.charts.position.data[0].length") ==
                    b.js("return window.dishmotionPage.live.rings.position.capacity"), "a full window", 120)
        js = ("window.gc(); window.dishmotionPage.live.drawMs.length = 0;"
              "window.dishmotionPage.live.canvasMs.length = 0;"
              "return [window.dishmotionPage.samples, performance.memory.usedJSHeapSize,"
              " document.getElementsByTagName('*').length]")
        n0, heap0, nodes0 = b.js(js)
        t0 = d.get("/api/v1/status")["time"]
        w0 = time.time()
        draws, canvas = [], []
        while time.time() - w0 < seconds:
            time.sleep(1.0)
            d_, c_ = b.js("const l = window.dishmotionPage.live, d = [l.drawMs.slice(), l.canvasMs.slice()];"
                          "l.drawMs.length = 0; l.canvasMs.length = 0; return d;")
            draws += d_
            canvas += c_
        n1, heap1, nodes1 = b.js(js)
        t1 = d.get("/api/v1/status")["time"]
        wall = time.time() - w0
        sent = (t1 - t0) * 10.0  # the telemetry rate is 10 Hz on the service's clock
        draws.sort()
        canvas.sort()
        p = lambda v, q: v[min(len(v) - 1, int(q * (len(v) - 1)))]  # noqa: E731
        # A redraw: the frame's script (setData of the four charts, the table, the diagram) and the four
        # canvases it draws.
        return {"scale": scale, "samples_per_s": (n1 - n0) / wall, "received_fraction": (n1 - n0) / sent,
                "draws_per_s": len(draws) / wall, "draw_p50_ms": p(draws, 0.5), "draw_p99_ms": p(draws, 0.99),
                "canvas_p50_ms": p(canvas, 0.5), "canvas_p99_ms": p(canvas, 0.99),
                "draw_share": (sum(draws) + sum(canvas)) / (wall * 1000.0), "heap_mb": (heap0 / 2**20, heap1 / 2**20),
                "nodes": (nodes0, nodes1), "axes": len(axes_mm(d.get("/api/v1/status")))}
    finally:
        if b is not None:
            b.quit()
        d.stop()


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=30.0)
    a = ap.parse_args()
    import tempfile
    for scale in (1, 20):
        with tempfile.TemporaryDirectory() as tmp:
            import pathlib
            r = phase(pathlib.Path(tmp), scale, a.seconds)
        print(f"clock x{r['scale']:<3} {r['axes']} axes: {r['samples_per_s']:6.1f} samples/s received "
              f"({100 * r['received_fraction']:.1f}% of those sent), {r['draws_per_s']:.1f} redraws/s, "
              f"frame script p50 {r['draw_p50_ms']:.2f} ms p99 {r['draw_p99_ms']:.2f} ms, "
              f"one chart's canvas p50 {r['canvas_p50_ms']:.2f} ms p99 {r['canvas_p99_ms']:.2f} ms, "
              f"{100 * r['draw_share']:.1f}% of the wall time drawing; JS heap {r['heap_mb'][0]:.1f} -> "
              f"{r['heap_mb'][1]:.1f} MB, DOM {r['nodes'][0]} -> {r['nodes'][1]} nodes over {a.seconds:.0f} s")


if __name__ == "__main__":
    main()
