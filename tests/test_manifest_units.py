"""`deploy units` and the manifest's process arguments: what systemd will run on each host."""

from __future__ import annotations

from pathlib import Path

from conftest import ROOT, run_cli

from qubot_fleet.deployment.manifest import load_manifest

EXAMPLE = ROOT / "deploy" / "fleet.example.toml"


_cli = run_cli


def _env(path: Path) -> dict[str, str]:
    return dict(line.split("=", 1) for line in path.read_text().splitlines() if line and not line.startswith("#"))


def test_units_env_files_for_one_host(tmp_path: Path) -> None:
    r = _cli("deploy", "units", "--manifest", str(EXAMPLE), "--host", "beta", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "qubot@q03 qubot@q04" in r.stdout and "mainframe" not in r.stdout
    fleet = _env(tmp_path / "fleet.env")
    assert fleet["QF_ROUTER"] == "router-beta" and fleet["QF_CONFIGS"] == "/etc/qubot-fleet/certs"
    q3 = _env(tmp_path / "qubot-q03.env")["QF_QUBOT_ARGS"].split()
    assert q3[q3.index("--start") + 1] == "12,0" and q3[q3.index("--rate") + 1] == "5"
    assert not (tmp_path / "qubot-q01.env").exists()  # q01 runs on alpha


def test_units_refuse_what_systemd_cannot_carry(tmp_path: Path) -> None:
    m = tmp_path / "fleet.toml"
    m.write_text('[hosts.a]\nlisten = ["tcp/127.0.0.1:7447"]\n[[qubots]]\nid = "q01"\nargs = ["--note", "two words"]\n')
    r = _cli("deploy", "units", "--manifest", str(m), "--out", str(tmp_path / "u"), "--configs", str(tmp_path))
    assert r.returncode == 2 and "two words" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = _cli("deploy", "units", "--manifest", str(EXAMPLE), "--out", str(tmp_path / "u"))
    assert r.returncode == 2 and "--host is required" in r.stderr
    r = _cli("deploy", "units", "--manifest", str(EXAMPLE), "--host", "beta", "--out", str(m / "x"))
    assert r.returncode == 2 and "cannot write" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_map_beside_the_manifest_is_passed_as_an_absolute_path(tmp_path: Path) -> None:
    (tmp_path / "tiny.txt").write_text("S..\n.#.\n..G\n")
    (tmp_path / "fleet.toml").write_text(
        'world = "tiny.txt"\n[hosts.a]\nlisten = ["tcp/127.0.0.1:7447"]\n[[qubots]]\nid = "q01"\nstart = [0, 2]\n'
    )
    m = load_manifest(tmp_path / "fleet.toml")
    argv = m.qubot_argv(m.qubots[0])
    assert argv[argv.index("--map") + 1] == str((tmp_path / "tiny.txt").resolve())
