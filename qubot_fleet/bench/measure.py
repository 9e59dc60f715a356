"""Small measuring tools shared by the benchmarks: percentiles, process RSS and CPU, the machine.

Linux `/proc` is read directly (no psutil), which is what the fleet runs on.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0-100) by linear interpolation; nan for no values."""
    if not values:
        return float("nan")
    xs = sorted(values)
    pos = (len(xs) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def rss_bytes(pid: int) -> int:
    """Resident set size of a process (0 when it is gone)."""
    try:
        with open(f"/proc/{pid}/statm") as fh:
            return int(fh.read().split()[1]) * _PAGE
    except (OSError, IndexError, ValueError):
        return 0


def uss_bytes(pid: int) -> int:
    """Private (unshared) bytes of a process, from smaps_rollup: RSS counts the shared
    library pages (zenoh's, numpy's, libpython's) in every process that maps them; USS is
    what one more process adds to the machine (0 when it is gone)."""
    return _rollup(pid, ("Private_Clean:", "Private_Dirty:"))


def pss_bytes(pid: int) -> int:
    """Proportional set size: each shared page divided among the processes mapping it (a
    zygote's pages split over its children); the processes' PSS add up to the machine's."""
    return _rollup(pid, ("Pss:",))


def _rollup(pid: int, fields: tuple[str, ...]) -> int:
    total = 0
    try:
        with open(f"/proc/{pid}/smaps_rollup") as fh:
            for line in fh:
                if line.startswith(fields):
                    total += int(line.split()[1]) * 1024
    except (OSError, IndexError, ValueError):
        return 0
    return total


def cpu_seconds(pid: int) -> float:
    """User + system CPU time a process has used so far."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / _CLK_TCK
    except (OSError, IndexError, ValueError):
        return 0.0


@dataclass
class CpuMeter:
    """CPU use of a process between `start()` and `stop()`, as a fraction of one core."""

    pid: int
    _cpu0: float = 0.0
    _t0: float = 0.0

    def start(self) -> None:
        import time

        self._cpu0, self._t0 = cpu_seconds(self.pid), time.monotonic()

    def stop(self) -> float:
        import time

        dt = time.monotonic() - self._t0
        return (cpu_seconds(self.pid) - self._cpu0) / dt if dt > 0 else 0.0


def machine_line() -> str:
    """One line naming the machine and how busy it was when a benchmark started: figures
    from a shared 2-core box mean little without the load average beside them."""
    model = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem = ""
    try:
        with open("/proc/meminfo") as fh:
            kb = int(fh.readline().split()[1])
            mem = f", {kb / 2**20:.1f} GiB RAM"
    except (OSError, IndexError, ValueError):
        pass
    try:
        load = "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:
        load = "load average unknown"
    return f"machine: {os.cpu_count()} cores ({model}){mem}; {load}"
