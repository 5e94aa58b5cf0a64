"""A one-line progress bar on stderr for ``simulate(progress=True)``."""

import sys
import time


class ProgressBar:
    """Simulated time, wall time and the time left at the current rate of simulated time; redrawn at most
    four times a second."""

    width = 24

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.started = time.perf_counter()
        self.drawn = None
        self.shown = False

    def __call__(self, t, t_end):
        now = time.perf_counter()
        if self.drawn is not None and now - self.drawn < 0.25 and t < t_end:
            return
        self.drawn = now
        wall = now - self.started
        done = min(max(t / t_end, 0.0), 1.0)
        left = f"{wall * (1.0 - done) / done:.1f} s" if done > 0 else "?"
        filled = int(round(done * self.width))
        self.shown = True  # before writing: an interrupt mid-line still gets its newline from close()
        self.stream.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * done:5.1f}%  "
                          f"t = {t:.4g} / {t_end:.4g} s  wall {wall:.1f} s  left {left}   ")
        self.stream.flush()

    def close(self):
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
