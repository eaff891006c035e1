"""Benchmarks of the detectors package: ours vs the alternative, with the ratio.

Run:  python -m benchmarks.bench_detectors          (24-hour stream shortened to 1 hour)
      python -m benchmarks.bench_detectors --full   (the full 8.64e7-sample stream)

Times are best-of-repeats wall-clock (time.perf_counter) and process CPU time
(time.process_time); the machine is shared, so the 1-minute load is printed too.
"""

from __future__ import annotations

import argparse
import os
import resource
import time

import numpy as np

from benchmarks._common import best_of, load, machine_header, ratio_row, uptime
from detectors import (
    CUSUM,
    EWMA,
    GLRCUSUM,
    AdaptiveGLRT,
    FixedThresholdGLRT,
    VarianceCUSUM,
    WindowedGLRT,
    glrt_scan,
)
from detectors.adaptive import HysteresisAlarm


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def row(name, ours, alt, unit, target=None):
    print(ratio_row(name, ours, alt, unit, target))


def naive_scan(x, lo, hi):
    # what generic change-point code does: recompute both segment variances per candidate
    n = len(x)
    v0 = np.var(x)
    stat = np.array(
        [
            n * np.log(v0) - k * np.log(np.var(x[:k])) - (n - k) * np.log(np.var(x[k:]))
            for k in range(lo, hi + 1)
        ]
    )
    return stat


class PyCUSUM:
    """Pure-Python tabular CUSUM (the alternative)."""

    def __init__(self, k=0.5, h=4.0):
        self.k, self.h, self.sp, self.sn = k, h, 0.0, 0.0

    def update(self, x):
        self.sp = max(0.0, self.sp + x - self.k)
        self.sn = max(0.0, self.sn - x - self.k)
        s = max(self.sp, self.sn)
        if s > self.h:
            self.sp = self.sn = 0.0
        return s


def bench_scan(rng):
    n = 20_000
    x = 1e3 + rng.normal(size=n)
    x[12_345:] += 0.05
    x[12_345:] *= 1.05
    glrt_scan(x[:100])
    w_ours, _, ours = best_of(lambda: glrt_scan(x), 5)
    w_alt, _, alt = best_of(lambda: naive_scan(x, 2, n - 2), 1)
    same = ours.best == int(np.argmax(alt)) + 2
    print(
        f"glrt_scan N=2e4: best n0 ours {ours.best}, O(N^2) {int(np.argmax(alt)) + 2} "
        f"(same: {same}); max difference / max "
        f"{np.max(np.abs(ours.statistic - alt)) / np.abs(alt).max():.1e}"
    )
    row("glrt_scan N=2e4 (runs per second)", 1 / w_ours, 1 / w_alt, "1/s", None)
    print(f"{'':44s} speed-up {w_alt / w_ours:.0f}x (target >= 200x)")


def bench_windowed(rng):
    n = 100_000
    x = 1e3 + 0.1 * rng.normal(size=n)
    for mode in ("sliding", "growing"):
        det = WindowedGLRT(window=1202, mode=mode)
        assert det.n_candidates == 1199
        det.run(x[:2000])

        def ours(det=det):
            det.reset()
            return det.run(x).statistic

        w, c, stat = best_of(ours, 3)
        m = 300
        seg = x[: 1202 + m]

        def alt(seg=seg, m=m):
            return [glrt_scan(seg[k - 1201 : k + 1]).max for k in range(1201, 1201 + m)]

        wa, ca, _ = best_of(alt, 3)
        row(f"WindowedGLRT {mode}, 1199 candidates (wall)", n / w, m / wa, "samples/s", 2e5)
        row(f"WindowedGLRT {mode}, 1199 candidates (CPU)", n / c, m / ca, "samples/s", 2e5)
        # exactness: the statistic against glrt_scan of the same data (for growing
        # mode the whole record so far), early, mid-stream and at the end
        err = 0.0
        for k in (1201, 1500, n // 2, n - 1):
            off = k - 1201 if mode == "growing" else 0
            ref = glrt_scan(
                x[: k + 1] if mode == "growing" else x[k - 1201 : k + 1], 2 + off, 1200 + off
            ).max
            err = max(err, abs(stat[k] - ref) / max(1.0, abs(ref)))
        print(f"{'':44s} max relative difference to glrt_scan: {err:.1e}")
    print(f"{'':44s} alternative: glrt_scan of the window at every sample")


def bench_streaming(rng):
    """update() in a Python loop against run() of the same samples (the batch path)."""
    n_run, n_upd = 60_000, 20_000
    x = 1e3 + 0.1 * rng.normal(size=n_run)
    xs = x[:n_upd].tolist()
    dets = [
        ("WindowedGLRT sliding", WindowedGLRT(window=1202)),
        ("WindowedGLRT growing", WindowedGLRT(window=1202, mode="growing")),
        ("AdaptiveGLRT sliding", AdaptiveGLRT(window=1202)),
    ]
    for name, det in dets:
        det.run(x[:2000])
        det.reset()

        def batch(det=det):
            det.reset()
            det.run(x)

        def loop(det=det):
            det.reset()
            upd = det.update
            for v in xs:
                upd(v)

        wr, cr, _ = best_of(batch, 3)
        wu, cu, _ = best_of(loop, 3)
        label = f"{name}.update loop, 1199 cand."
        row(f"{label} (wall)", n_upd / wu, n_run / wr, "samples/s", 1e5)
        row(f"{label} (CPU)", n_upd / cu, n_run / cr, "samples/s", 1e5)
    print(f"{'':44s} alternative: run() of a {n_run}-sample chunk (the batch path)")


def bench_cusum(rng):
    x = rng.normal(size=1_000_000)
    det = CUSUM()
    det.run(x[:10])
    w, c, _ = best_of(lambda: det.run(x), 7)
    xs = x[:200_000].tolist()
    py = PyCUSUM()
    wa, _, _ = best_of(lambda: [py.update(v) for v in xs], 3)
    row("CUSUM.run, 1e6-sample chunks (wall)", len(x) / w, len(xs) / wa, "samples/s", 5e7)
    row("CUSUM.run, 1e6-sample chunks (CPU)", len(x) / c, len(xs) / wa, "samples/s", 5e7)
    det.reset()
    upd = det.update

    def loop():
        for v in xs:
            upd(v)

    wu, _, _ = best_of(loop, 3)
    row("CUSUM.update in a Python loop", len(xs) / wu, len(xs) / wa, "samples/s", 5e5)
    print(f"{'':44s} alternative: a pure-Python CUSUM class, update per sample")


def bench_glr(rng):
    """GLRCUSUM(window=None) (functional pruning) against Focus and the windowed kernel."""
    n = 2_000_000
    x = rng.normal(size=n)
    # in control, never alarming: every change time since the start, as Focus computes it
    exact = GLRCUSUM(window=None, h=np.inf)
    win = GLRCUSUM(window=2000, h=np.inf)
    exact.run(x[:10])
    win.run(x[:10])

    def ours():
        exact.reset()
        return exact.run(x).statistic

    _, c_ours, stat = best_of(ours, 5)
    m_win = 100_000
    _, c_win, stat_w = best_of(lambda: (win.reset(), win.run(x[:m_win]))[1].statistic, 3)
    line = f"{'':44s} hull: at most {exact.hull_peak} vertices per side over {n:.0e} samples"
    try:
        from changepoint_online import Focus, Gaussian
    except ImportError:
        print("changepoint-online not installed: GLRCUSUM(window=None) against Focus skipped")
        c_focus = None
    else:
        m_focus = 20_000
        xs = x[:m_focus].tolist()

        def focus():
            f = Focus(Gaussian(loc=0.0), side="both")
            out = []
            for v in xs:
                f.update(v)
                out.append(f.statistic())
            return np.array(out)

        _, c_focus, ref = best_of(focus, 2)
        err = np.max(np.abs(stat[:m_focus] - ref) / np.maximum(ref, 1e-300))
        line += f"; max relative difference to Focus {err:.1e}"
    werr = np.max(np.abs(stat[:2000] - stat_w[:2000]) / np.maximum(stat_w[:2000], 1e-300))
    line += f"; to window=2000 within its first window {werr:.1e}"
    per = c_ours / n
    print(f"GLRCUSUM(window=None).run: {per * 1e9:.0f} ns/sample CPU ({load()})")
    row("vs GLRCUSUM(window=2000).run (CPU)", 1 / per, m_win / c_win, "samples/s")
    print(f"{'':44s} speed-up {c_win / m_win / per:.1f}x (target >= 10x)")
    if c_focus is not None:
        row("vs changepoint-online Focus (CPU)", 1 / per, m_focus / c_focus, "samples/s")
        print(f"{'':44s} speed-up {c_focus / m_focus / per:.0f}x (target >= 100x)")
    print(line)


def bench_glr_day():
    """24 hours at 1 kHz (8.64e7 samples) through GLRCUSUM(window=None) without a restart."""
    n_total, chunk = 86_400_000, 1_000_000
    rng = np.random.default_rng(2025)
    det = GLRCUSUM(window=None, mu0=1e3, sigma=0.1, h=np.inf)
    rss = [rss_mib()]
    cpu = 0.0
    peaks = []
    for i in range(n_total // chunk):
        x = 1e3 + 0.1 * rng.standard_normal(chunk)
        c0 = time.process_time()
        det.run(x)
        cpu += time.process_time() - c0
        peaks.append(det.hull_peak)
        if i % 12 == 0:
            rss.append(rss_mib())
    rss.append(rss_mib())
    print(
        f"GLRCUSUM(window=None), {n_total:.3g} in-control samples (24 h at 1 kHz), no restart: "
        f"{cpu:.1f} s CPU ({cpu / n_total * 1e9:.0f} ns/sample, {load()})"
    )
    print(
        f"  hull peak {det.hull_peak} vertices per side (after 1e6 / 1e7 / 8.64e7 samples: "
        f"{peaks[0]} / {peaks[9]} / {peaks[-1]}), now {det.hull_size}; capacity drops "
        f"{det.hull_truncations}; RSS [MiB] {', '.join(f'{r:.0f}' for r in rss)}"
    )


def bench_update(rng):
    """update() per sample against run() per sample, every built-in (CPU time).

    Target: update <= 2 x run + about 1 us (the cost of one call from Python).
    """
    x = rng.normal(size=200_000)
    xs = x[:20_000].tolist()
    dets = [
        CUSUM(),
        EWMA(),
        VarianceCUSUM(),
        GLRCUSUM(window=200),
        GLRCUSUM(window=2000),
        GLRCUSUM(window=None),
        WindowedGLRT(window=103),
        FixedThresholdGLRT(1e9, window=103),
        AdaptiveGLRT(window=103),
        WindowedGLRT(window=1202),
        HysteresisAlarm(),
    ]
    print(f"update() in a Python loop against run() of 2e5 samples, CPU per sample ({load()})")
    for det in dets:
        det.run(x[:300])
        det.update(0.1)

        def batch(det=det):
            det.reset()
            det.run(x)

        def loop(det=det):
            det.reset()
            upd = det.update
            for v in xs:
                upd(v)

        _, cr, _ = best_of(batch, 3)
        _, cu, _ = best_of(loop, 3)
        r, u = cr / len(x) * 1e6, cu / len(xs) * 1e6
        ok = "met" if u <= 2 * r + 1.0 else "NOT met"
        name = repr(det).split("(")[0]
        if hasattr(det, "window"):
            name += f"(window={det.window})"
        print(
            f"  {name:38s} run {r:7.3f} us  update "
            f"{u:7.3f} us  update - 2 run = {u - 2 * r:6.3f} us (target <= 1 us: {ok})"
        )


def bench_stream(full):
    n_total = 86_400_000 if full else 3_600_000
    chunk = 100_000
    rng = np.random.default_rng(2024)
    glrt = WindowedGLRT(window=1202)
    cus = CUSUM(mu0=1e3, sigma=0.1)
    rss = []
    t0 = time.perf_counter()
    alarms = 0
    for i in range(n_total // chunk):
        x = 1e3 + 0.1 * rng.standard_normal(chunk)
        glrt.run(x)
        alarms += int(cus.run(x).alarm.sum())
        if i % max(1, (n_total // chunk) // 8) == 0:
            rss.append(rss_mib())
    wall = time.perf_counter() - t0
    rss.append(rss_mib())
    print(
        f"stream of {n_total:.3g} samples ({n_total / 3.6e6:.2f} h at 1 kHz), {chunk}-sample "
        f"chunks, WindowedGLRT(1202) + CUSUM: {wall:.1f} s, {n_total / wall:.3g} samples/s"
    )
    print(f"  RSS during the run [MiB]: {', '.join(f'{r:.0f}' for r in rss)}")
    print(f"  peak RSS {peak_rss_mib():.0f} MiB; CUSUM alarms {alarms}")


def bench_page_hinkley(rng):
    """river_page_hinkley's compiled recursion against River's own PageHinkley.update."""
    try:
        from river import drift
    except ImportError:
        print("river not installed: river_page_hinkley against River skipped")
        return
    from detectors.peers import RiverPageHinkley

    x = rng.normal(size=1_000_000)
    det = RiverPageHinkley(threshold=np.inf)
    det.run(x[:10])
    _, c, _ = best_of(lambda: (det.reset(), det.run(x))[1].statistic, 5)
    xs = x[:100_000].tolist()

    def river():
        ph = drift.PageHinkley(threshold=1e300)
        for v in xs:
            ph.update(v)
        return ph._sum_increase

    _, c_river, _ = best_of(river, 3)
    row("river_page_hinkley.run vs River (CPU)", len(x) / c, len(xs) / c_river, "samples/s")
    print(f"{'':44s} alternative: River's PageHinkley.update per sample (same statistic)")


def main():
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--full", action="store_true", help="run the full 24-hour (8.64e7-sample) stream"
    )
    ap.add_argument(
        "--only",
        choices=[
            "scan",
            "windowed",
            "streaming",
            "cusum",
            "glr",
            "glr_day",
            "update",
            "stream",
            "page_hinkley",
        ],
        default=None,
    )
    args = ap.parse_args()
    print(machine_header())
    rng = np.random.default_rng(0)
    parts = {
        "scan": lambda: bench_scan(rng),
        "windowed": lambda: bench_windowed(rng),
        "streaming": lambda: bench_streaming(rng),
        "cusum": lambda: bench_cusum(rng),
        "glr": lambda: bench_glr(rng),
        "update": lambda: bench_update(rng),
        "glr_day": bench_glr_day,
        "stream": lambda: bench_stream(args.full),
        "page_hinkley": lambda: bench_page_hinkley(rng),
    }
    for name, fn in parts.items():
        if args.only in (None, name):
            fn()
    print(f"at the end: {uptime()}")


if __name__ == "__main__":
    main()
