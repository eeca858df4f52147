"""Progress lines on stderr: durations as they read ('42 s', '7 min'), the
run engine's one line for all its tasks (done/total, failed, could not run,
reused, elapsed, the time left) and its reports of records run again."""

import math
import sys
import threading
import time

__all__ = ["FormatSeconds", "TaskProgress", "StoreReports"]

#: Names reported one by one on stderr per reason before a count.
_REPORTED_NAMES = 20
_YEAR = 365.25 * 86400


def FormatSeconds(seconds: float) -> str:
    """A duration for progress lines: '42 s', '7 min', '1.5 h', '3 days', '32
    years', '? s'."""
    if not math.isfinite(seconds):
        return "? s"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    if seconds < 2 * _YEAR:
        return f"{seconds / 86400:.0f} days"
    return f"{seconds / _YEAR:.0f} years"


class TaskProgress:
    """One line on stderr: done/total, failed (their inputs), could not run (their
    environment; only when there are some), reused, elapsed and the time left
    for all the runs. On a terminal it is rewritten in place (every second, also
    while no run ends); otherwise it is printed at every tenth of the runs, at
    most every `interval` s as runs end, and every `heartbeat` s while none does.

    The time left is the wall time per unit of cost of the runs computed so far
    times the cost of the runs left, shared by the workers (no more of them than
    runs left), counted down from the last run that ended."""

    def __init__(
        self,
        label: str,
        costs: dict[str, float],
        parallel: int,
        *,
        enabled: bool,
        interval: float = 5.0,
        heartbeat: float = 30.0,
    ):
        self._label, self._costs = label, costs
        self._total, self._parallel = len(costs), max(parallel, 1)
        self._enabled = enabled and self._total > 0
        self._tty = sys.stderr.isatty()
        self._interval, self._heartbeat = interval, heartbeat
        self._start = self._last = time.perf_counter()
        self._next_tenth = 1
        self.done = self.failed = self.not_run = self.reused = 0
        self._cost_left = sum(costs.values())
        self._wall = self._run_cost = 0.0
        self._estimate, self._estimated_at = math.inf, self._start
        self._printed_done = -1
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._ticker = None

    def Start(self) -> None:
        """Starts the line's updates while no run ends."""
        if self._enabled and self._ticker is None:
            period = 1.0 if self._tty else self._heartbeat
            self._ticker = threading.Thread(
                target=self._Tick, args=(period,), daemon=True
            )
            self._ticker.start()

    def _Tick(self, period: float) -> None:
        while not self._stop.wait(period):
            with self._lock:
                if time.perf_counter() - self._last >= period * 0.99:
                    self._Print(final=False)

    def Add(self, record: dict) -> None:
        with self._lock:
            cost = self._costs[record["key"]]
            self.done += 1
            self.failed += record["status"] == "failed"
            self.not_run += record["status"] == "not_run"
            self._cost_left -= cost
            if record["reused"]:
                self.reused += 1
            else:
                self._wall += record["wall_seconds"]
                self._run_cost += cost
            now = time.perf_counter()
            left = self._total - self.done
            if left == 0:
                self._estimate = 0.0
            elif self._run_cost > 0 and self._wall > 0:
                parallel = min(self._parallel, left)
                rate = self._wall / self._run_cost
                self._estimate = rate * max(self._cost_left, 0.0) / parallel
            self._estimated_at = now
            self._Report()

    def Remaining(self, now: float | None = None) -> float:
        """Seconds left (inf before any computed run has ended)."""
        now = time.perf_counter() if now is None else now
        if self.done == self._total:
            return 0.0
        return max(self._estimate - (now - self._estimated_at), 0.0)

    def Line(self) -> str:
        now = time.perf_counter()
        not_run = f"{self.not_run} could not run, " if self.not_run else ""
        return (
            f"{self._label}: {self.done}/{self._total} done, {self.failed} failed, "
            f"{not_run}{self.reused} reused, {FormatSeconds(now - self._start)} "
            "elapsed, "
            f"about {FormatSeconds(self.Remaining(now))} left"
        )

    def _Print(self, *, final: bool) -> None:
        if self._tty:
            end = "\n" if final else ""
            print(f"\r{self.Line()}\033[K", end=end, file=sys.stderr, flush=True)
        else:
            print(self.Line(), file=sys.stderr, flush=True)
        self._last = time.perf_counter()
        self._printed_done = self.done

    def _Report(self) -> None:
        if not self._enabled:
            return
        now = time.perf_counter()
        if self._tty:
            if now - self._last >= 0.2:
                self._Print(final=False)
            return
        tenth = self.done * 10 >= self._next_tenth * self._total
        if tenth or now - self._last >= self._interval:
            self._Print(final=False)
            while self._next_tenth * self._total <= self.done * 10:
                self._next_tenth += 1

    def Close(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join()
        if self._enabled:
            with self._lock:
                # Off a terminal, the last line may already say it all.
                if self._tty or self._printed_done != self.done:
                    self._Print(final=True)


class StoreReports:
    """Names reported on stderr, per reason, up to _REPORTED_NAMES each (with
    their detail: a file, an error)."""

    def __init__(self, label: str):
        self._label, self._names = label, {}

    def Add(self, reason: str, name: str, *, detail: str | None = None) -> None:
        names = self._names.setdefault(reason, [])
        names.append(name)
        if len(names) <= _REPORTED_NAMES:
            line = f"{self._label}: {name}: {reason}"
            if detail:
                line += f": {detail}"
            print(line, file=sys.stderr, flush=True)

    def Close(self) -> None:
        for reason, names in self._names.items():
            if len(names) > _REPORTED_NAMES:
                print(
                    f"{self._label}: {len(names)} runs in all: {reason}",
                    file=sys.stderr,
                    flush=True,
                )
