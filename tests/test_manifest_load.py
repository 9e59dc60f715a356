"""The fleet manifest: the shipped example loads; every mistake is one line naming the field."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import ROOT

from qubot_fleet.deployment.manifest import FleetManifest, ManifestError, load_manifest, parse_manifest

EXAMPLE = ROOT / "deploy" / "fleet.example.toml"
ONE_HOST = {"hosts": {"here": {"listen": ["tcp/127.0.0.1:7447"]}}, "qubots": [{"id": "q01", "start": [4, 4]}]}


def test_the_shipped_example_loads_and_answers_per_host() -> None:
    m = load_manifest(EXAMPLE)
    assert isinstance(m, FleetManifest) and m.source == EXAMPLE.resolve()
    assert [q.id for q in m.qubots_on("alpha")] == ["q01", "q02"]
    assert [q.id for q in m.qubots_on("beta")] == ["q03", "q04"]
    assert m.runs_mainframe("alpha") and not m.runs_mainframe("beta")
    assert m.runs_qnet("alpha") and not m.runs_qnet("beta")
    assert m.local_endpoint("beta") == "tls/127.0.0.1:7447"  # listens on 0.0.0.0: reach it on loopback
    assert m.router_name("beta") == "router-beta"
    assert set(m.certificate_names()) >= {"router-alpha", "router-beta", "mainframe", "cli", "qubot-q04"}
    assert m.config_path("qubot-q03") == Path("/etc/qubot-fleet/certs/qubot-q03.json5")
    q3 = m.qubot_argv(m.qubots[2])
    assert q3[:3] == ["qubot", "--id", "q03"] and "--rate" in q3 and q3[q3.index("--rate") + 1] == "5"
    assert q3[q3.index("--start") + 1] == "12,0" and q3[q3.index("--seed") + 1] == "3"
    assert m.qubot_argv(m.qubots[3])[m.qubot_argv(m.qubots[3]).index("--seed") + 1] == "42"
    kw = m.plan_kwargs("beta")
    assert kw["qubot_ids"] == ["q03", "q04"] and kw["db"] is None and kw["qnet"] is False
    assert kw["starts"] == {"q03": (12, 0), "q04": (12, 12)}


def test_json_and_relative_paths(tmp_path: Path) -> None:
    path = tmp_path / "fleet.json"
    path.write_text(json.dumps({**ONE_HOST, "mainframe": {"db": "state/fleet.db"}}))
    m = load_manifest(path)
    assert m.plan_kwargs("here")["db"] == (tmp_path / "state" / "fleet.db").resolve()
    assert m.mainframe_argv()[:3] == ["mainframe", "--fleet", "default"]
    assert m.config_path("cli") is None  # no [security]: plain configs


@pytest.mark.parametrize(
    "change, expected",
    [
        ({"hosts": {}}, "hosts"),
        ({"qubots": [{"id": "Q 1"}]}, "invalid qubot id"),
        ({"qubots": [{"id": "q01"}, {"id": "q01"}]}, "appears twice"),
        ({"qubots": [{"id": "q01", "host": "mars"}]}, "unknown host 'mars'"),
        ({"qubots": [{"id": "q01", "start": [0, 1, 2]}]}, "qubots.0.start"),
        ({"qubots": [{"id": "q01", "start": [1, 1]}]}, "not a free cell"),
        ({"qubots": [{"id": "q01", "map": "no-such-map"}]}, "map 'no-such-map'"),
        ({"qubots": [{"id": "q01", "rate": 0}]}, "qubots.0.rate"),
        ({"rate": -1}, "rate"),
        ({"hosts": {"here": {"listen": ["127.0.0.1:7447"]}}}, "invalid endpoint"),
        ({"hosts": {"here": {"listen": ["tcp/127.0.0.1:7447"]}}, "security": {"certs": "c"}}, "not tls/"),
        ({"colour": "blue"}, "colour"),
        ({"fleet": "Big Fleet"}, "invalid fleet"),
    ],
)
def test_mistakes_are_one_line_naming_the_field(change: dict, expected: str) -> None:
    with pytest.raises(ManifestError) as info:
        parse_manifest({**ONE_HOST, **change}, Path("fleet.toml"))
    msg = str(info.value)
    assert expected in msg and "\n" not in msg and msg.startswith("fleet.toml: ")


def test_several_hosts_need_explicit_hosts() -> None:
    data = {
        "hosts": {"a": {"listen": ["tcp/127.0.0.1:7447"]}, "b": {"listen": ["tcp/127.0.0.1:7448"]}},
        "mainframe": {"host": "a"},
        "qnet": {"enabled": False},
        "qubots": [{"id": "q01"}],
    }
    with pytest.raises(ManifestError, match="qubot q01: `host` is required"):
        parse_manifest(data)
    with pytest.raises(ManifestError, match="no host 'c'"):
        parse_manifest({**data, "qubots": []}).qubots_on("c")


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(ManifestError, match="not found"):
        load_manifest(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("fleet = \n")
    with pytest.raises(ManifestError, match="not valid TOML"):
        load_manifest(bad)
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    with pytest.raises(ManifestError, match="top level"):
        load_manifest(bad)


def test_apply_manifest_fills_the_launchers_plan_or_says_what_it_cannot() -> None:
    from qubot_fleet.deployment.manifest import apply_manifest
    from qubot_fleet.ops.fleet_plan import FleetPlan

    base = FleetPlan(db=Path("runs/x/fleet.db"), record=Path("runs/x/fleet.mcap"))
    plan = apply_manifest(base, ROOT / "deploy" / "fleet.local.toml")
    assert plan.qubot_ids == ["q01", "q02", "q03", "q04"] and plan.qubots == 4
    assert plan.starts["q02"] == (0, 12) and plan.endpoint == "tcp/127.0.0.1:7447"
    assert plan.db == Path("runs/x/fleet.db")  # the manifest names none: the run's own is kept
    assert plan.extra_mainframe == ["--max-attempts", "3"]
    with pytest.raises(ManifestError, match=r"cannot start this yet: TLS.*q03, q04.*without the mainframe \(beta\)"):
        apply_manifest(base, EXAMPLE, host="beta")
    with pytest.raises(ManifestError, match="which host is this"):
        apply_manifest(base, EXAMPLE)
