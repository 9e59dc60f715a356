"""A missing optional package is one line naming its extra, exit 2, before any work
(issue 15, finding 7: a traceback after the whole run).

Absence is simulated, not real (the packages are installed here): the command runs as a
subprocess whose PYTHONPATH starts with a shim folder holding `matplotlib/__init__.py` and
`cryptography/__init__.py` (and `rosbags`) that raise ImportError, so `import matplotlib` fails as it would
on an install without the `plot` extra, while everything else imports as usual."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT

pytestmark = pytest.mark.long  # tens of seconds: scheduled first (conftest.py)

BLOCKED = ("matplotlib", "cryptography", "rosbags")


def without(tmp_path: Path, *args: str) -> tuple[subprocess.CompletedProcess[str], float]:
    shim = tmp_path / "shim"
    for name in BLOCKED:
        (shim / name).mkdir(parents=True, exist_ok=True)
        (shim / name / "__init__.py").write_text(f'raise ImportError("{name} blocked by the test")\n')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(shim), str(ROOT)]))
    t0 = time.monotonic()
    out = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", *args], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120
    )
    return out, time.monotonic() - t0


@pytest.mark.parametrize(
    "args, needle",
    [
        (["experiment", "chsh", "--plot", "s.png"], "'qubot-fleet[plot]'"),
        (["experiment", "cooperative", "--plot", "c.png"], "'qubot-fleet[plot]'"),
        (["bench", "soak", "--plot", "s.png"], "'qubot-fleet[plot]'"),
        (["bench", "recorder", "--plot", "r.png"], "'qubot-fleet[plot]'"),
        (["bench", "fleet", "--plot", "f.png"], "'qubot-fleet[plot]'"),
        (["experiment", "noise", "--plot", "n.png"], "'qubot-fleet[plot]'"),
        (["experiment", "qkd", "--plot", "k.png"], "'qubot-fleet[plot]'"),
        (["experiment", "grover-table", "--plot", "t.png"], "'qubot-fleet[plot]'"),
        (["experiment", "grover-navigate", "--plot", "g.png"], "'qubot-fleet[plot]'"),
        (["experiment", "patrol", "--plot", "p.png"], "'qubot-fleet[plot]'"),
        (["replay", "plot", "fleet.mcap", "-o", "r.png"], "'qubot-fleet[plot]'"),
        (["deploy", "certs", "--out", "certs", "--qubots", "q01"], "'qubot-fleet[deploy]'"),
        (["qubot", "--id", "q01", "--ros2"], "'qubot-fleet[ros2]'"),
        (["launch", "--ros2", "--port", "0", "--run-dir", "run"], "'qubot-fleet[ros2]'"),
    ],
)
def test_a_missing_optional_package_is_one_line_before_any_work(tmp_path: Path, args: list[str], needle: str) -> None:
    out, took = without(tmp_path, *args)
    assert out.returncode == 2 and out.stdout == "", (out.stdout, out.stderr)
    assert out.stderr.count("\n") == 1 and needle in out.stderr and "Traceback" not in out.stderr, out.stderr
    assert took < 30, f"{took:.1f} s: work was done before the check"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shim"]  # nothing written


def test_no_mcap_extra_is_declared_that_mcap_does_not_have() -> None:
    """Every install warned `mcap 1.6.0 does not provide the extra 'lz4'/'zstd'`."""
    import tomllib

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    mcap = [d for d in deps if d.startswith("mcap")]
    assert mcap and all("[" not in d for d in mcap)
    assert any(d.startswith("lz4") for d in deps) and any(d.startswith("zstandard") for d in deps)
