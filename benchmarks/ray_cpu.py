"""CPU time of the processes a local Ray starts, read from ``/proc`` (Linux), by kind.

CPU-seconds (user + system) count what a process itself computed, whatever else the machine
runs, so they are meaningful on a shared machine where wall-clock times are not. A sampler
thread walks this process's descendants every ``interval`` seconds and keeps each one's latest
CPU time; ``stop()`` takes a last sample (call it before ``ray.shutdown()``, which ends them).
A process that exits between two samples loses at most ``interval`` seconds of its CPU time.
"""

from __future__ import annotations

import os
import threading
import time
from collections import defaultdict
from pathlib import Path

_TICK = os.sysconf("SC_CLK_TCK")

# substring of the command line -> kind, first match wins
KINDS = [
    ("gcs_server", "gcs_server"),
    ("raylet", "raylet"),
    ("dashboard/agent.py", "dashboard agent (metrics)"),
    ("ray::DashboardAgent", "dashboard agent (metrics)"),
    ("runtime_env/agent", "runtime env agent"),
    ("ray::RuntimeEnvAgent", "runtime env agent"),
    ("dashboard/dashboard.py", "dashboard"),
    ("log_monitor.py", "log monitor"),
    ("monitor.py", "autoscaler monitor"),
    ("ray::IDLE", "idle worker"),
    ("ray::", "trial worker"),
    ("default_worker.py", "worker (starting)"),
]


def _stat(pid: int) -> tuple[int, float] | None:
    """``(ppid, cpu seconds)`` of ``pid``, None if it is gone."""
    try:
        s = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    f = s[s.rindex(")") + 2 :].split()  # after "pid (comm) "
    return int(f[1]), (int(f[11]) + int(f[12])) / _TICK


def _threads(pid: int) -> dict[int, tuple[str, float]]:
    """``{tid: (thread name, cpu seconds)}`` of ``pid``'s threads."""
    out = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for t in tids:
        try:
            s = Path(f"/proc/{pid}/task/{t}/stat").read_text()
        except OSError:
            continue
        f = s[s.rindex(")") + 2 :].split()
        out[int(t)] = (s[s.index("(") + 1 : s.rindex(")")], (int(f[11]) + int(f[12])) / _TICK)
    return out


def _cmdline(pid: int) -> str:
    try:
        return (
            Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        )
    except OSError:
        return ""


def kind_of(cmd: str) -> str:
    for sub, kind in KINDS:
        if sub in cmd:
            return kind
    return "other: " + cmd[:60]


class RayCPU:
    """Samples the CPU time of this process's descendants (Ray's processes) by kind."""

    def __init__(self, interval: float = 0.2) -> None:
        self.interval = interval
        self.cpu: dict[int, float] = {}
        self.cmd: dict[int, str] = {}
        self.threads: dict[tuple[int, int], tuple[str, float]] = {}
        """``(pid, tid) -> (name, cpu)``. Python threads keep the process's name (a trial runs
        in one of a worker's Python threads); Ray's C++ threads (core worker, gRPC, io) name
        themselves."""
        self.own_cpu = 0.0
        """CPU seconds of the sampler thread itself (in this process: subtract it from the
        driver's)."""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def start(self) -> RayCPU:
        self._thread.start()
        return self

    def _loop(self) -> None:
        t0 = time.thread_time()
        while not self._stop.is_set():
            self.sample()
            self.own_cpu = time.thread_time() - t0
            self._stop.wait(self.interval)

    def sample(self) -> None:
        me = os.getpid()
        parent: dict[int, int] = {}
        cpu: dict[int, float] = {}
        for p in os.listdir("/proc"):
            if p.isdigit():
                st = _stat(int(p))
                if st is not None:
                    parent[int(p)], cpu[int(p)] = st
        for pid in cpu:
            q, seen = pid, 0
            while q in parent and q != me and seen < 64:
                q, seen = parent[q], seen + 1
            if q == me and pid != me:
                self.cpu[pid] = max(self.cpu.get(pid, 0.0), cpu[pid])
                for tid, (name, c) in _threads(pid).items():
                    old = self.threads.get((pid, tid), (name, 0.0))[1]
                    self.threads[(pid, tid)] = (name, max(old, c))
                # the title (ray::IDLE -> ray::ImplicitFunc) changes: keep the latest
                self.cmd[pid] = _cmdline(pid) or self.cmd.get(pid, "")

    def stop(self) -> dict[str, tuple[int, float]]:
        """Last sample; ``{kind: (processes, cpu seconds)}``."""
        self.sample()
        self._stop.set()
        self._thread.join()
        return self.by_kind()

    def python_threads(self, pid: int) -> float:
        """CPU of ``pid``'s threads named as its main thread (Python's; capped by the total)."""
        main = self.threads.get((pid, pid), ("", 0.0))[0]
        py = sum(c for (p, _), (n, c) in self.threads.items() if p == pid and n == main)
        return min(py, self.cpu.get(pid, py))

    def thread_names(self, kind: str) -> dict[str, float]:
        """CPU by thread name over the processes of ``kind``."""
        out: dict[str, float] = defaultdict(float)
        for (pid, _), (name, c) in self.threads.items():
            if kind_of(self.cmd.get(pid, "")) == kind:
                out[name] += c
        return dict(sorted(out.items(), key=lambda kv: -kv[1]))

    def by_kind(self) -> dict[str, tuple[int, float]]:
        """``{kind: (processes, cpu seconds)}``; trial workers split into their Python threads
        (the trials, and Ray's Python code running there) and Ray's C++ threads."""
        out: dict[str, list] = defaultdict(lambda: [0, 0.0])
        for pid, c in self.cpu.items():
            k = kind_of(self.cmd.get(pid, ""))
            if k == "trial worker":
                py = self.python_threads(pid)
                for kk, v in (
                    ("trial worker: Python threads", py),
                    ("trial worker: Ray C++ threads", c - py),
                ):
                    out[kk][0] += 1
                    out[kk][1] += v
                continue
            out[k][0] += 1
            out[k][1] += c
        return {k: (n, c) for k, (n, c) in sorted(out.items())}


def driver_cpu() -> float:
    """CPU seconds of this process so far (all its threads)."""
    t = os.times()
    return t.user + t.system


def table(kinds: dict[str, tuple[int, float]]) -> str:
    lines = [f"  {'process':30s} {'n':>3s} {'CPU s':>8s}"]
    for k, (n, c) in kinds.items():
        lines.append(f"  {k:30s} {n:3d} {c:8.2f}")
    own = sum(c for k, (n, c) in kinds.items() if k != "trial worker: Python threads")
    lines.append(f"  {'Ray (all but the trials)':30s} {'':3s} {own:8.2f}")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - a quick look at a running driver's tree
    r = RayCPU().start()
    time.sleep(1)
    print(table(r.stop()))
