"""Rendering the secure configs: every file zenoh accepts, every mistake named in one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import ROOT, run_cli

zenoh = pytest.importorskip("zenoh")
pytest.importorskip("cryptography")

from qubot_fleet.deployment import security as sec  # noqa: E402


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("certs")
    sec.make_certs(
        folder,
        ["router", "mainframe", "cli", "qnet", "recorder", "qubot-q01"],
        hosts={"router": ["alpha.example.org", "192.0.2.10"]},
    )
    return folder


_cli = run_cli


def test_certificates_name_their_process_and_chain_to_the_ca(certs: Path) -> None:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    ca = x509.load_pem_x509_certificate((certs / "ca.pem").read_bytes())
    cert = x509.load_pem_x509_certificate((certs / "router.pem").read_bytes())
    assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "router"
    cert.verify_directly_issued_by(ca)
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "alpha.example.org" in san.get_values_for_type(x509.DNSName)
    assert {str(a) for a in san.get_values_for_type(x509.IPAddress)} == {"127.0.0.1", "192.0.2.10"}
    assert (certs / "qubot-q01.key").stat().st_mode & 0o077 == 0, "private keys must be owner-only"
    users = dict(line.split(":", 1) for line in (certs / "users.txt").read_text().split())
    assert users == sec.read_passwords(certs) and len(set(users.values())) == len(users)


def test_reissuing_keeps_the_ca_and_the_passwords(certs: Path) -> None:
    ca, pw = (certs / "ca.pem").read_bytes(), sec.read_passwords(certs)["cli"]
    sec.make_certs(certs, ["qubot-q02"])
    assert (certs / "ca.pem").read_bytes() == ca and sec.read_passwords(certs)["cli"] == pw
    assert "qubot-q02" in sec.read_passwords(certs)


def test_a_broken_certificate_folder_is_named(tmp_path: Path) -> None:
    (tmp_path / "ca.pem").write_text("not a certificate")
    with pytest.raises(sec.SecurityError, match=r"ca\.key is not"):
        sec.make_certs(tmp_path, ["cli"])
    (tmp_path / "ca.key").write_text("not a key")
    with pytest.raises(sec.SecurityError, match="cannot read the CA"):
        sec.make_certs(tmp_path, ["cli"])


def test_a_ca_key_that_cannot_sign_is_named(certs: Path, tmp_path: Path) -> None:
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric import x25519

    (tmp_path / "ca.pem").write_bytes((certs / "ca.pem").read_bytes())
    key = x25519.X25519PrivateKey.generate()
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    (tmp_path / "ca.key").write_bytes(pem)
    with pytest.raises(sec.SecurityError, match="X25519PrivateKey: the CA key must be EC or RSA"):
        sec.make_certs(tmp_path, ["cli"])


def test_every_rendered_config_is_accepted_by_zenoh(certs: Path, tmp_path: Path) -> None:
    router = sec.router_config(
        certs, ["tls/127.0.0.1:7447"], ["tls/192.0.2.11:7447"], fleet="f1", qubots=["q01"], routers=["router-beta"]
    )
    files = [sec.write_config(tmp_path / "router.json5", router, "the router")]
    for name in ["mainframe", "cli", "qnet", "recorder", "qubot-q01"]:
        files.append(sec.write_config(tmp_path / f"{name}.json5", sec.node_config(certs, name, ["tls/127.0.0.1:7447"])))
    for f in files:
        zenoh.Config.from_file(str(f))  # zenoh rejects any unknown key
    acl = router["access_control"]
    assert acl["enabled"] and acl["default_permission"] == "deny"
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert subjects["qubot-q01"] == {"id": "qubot-q01", "cert_common_names": ["qubot-q01"], "usernames": ["qubot-q01"]}
    assert "router-beta" in subjects
    rule_ids = {r["id"] for r in acl["rules"]}
    assert all(set(p["rules"]) <= rule_ids for p in acl["policies"])
    cli = json.loads((tmp_path / "cli.json5").read_text())
    assert cli["mode"] == "client" and cli["connect"]["exit_on_failure"] is True
    q = json.loads((tmp_path / "qubot-q01.json5").read_text())
    assert q["listen"]["endpoints"] == [] and q["connect"]["timeout_ms"] == -1
    assert q["transport"]["link"]["tls"]["enable_mtls"] is True


def test_missing_files_and_bad_names_are_named(certs: Path, tmp_path: Path) -> None:
    with pytest.raises(sec.SecurityError, match=r"qubot-q09\.pem"):
        sec.node_config(certs, "qubot-q09", ["tls/127.0.0.1:7447"])
    with pytest.raises(ValueError, match="invalid qubot id"):
        sec.access_control("f", ["Bad/Id"])
    with pytest.raises(sec.SecurityError, match="no router endpoint"):
        sec.node_config(certs, "cli", [])
    with pytest.raises(sec.SecurityError, match=r"passwords\.json"):
        sec.node_config(tmp_path, "cli", ["tls/127.0.0.1:7447"], tls=False)


def test_deploy_commands_write_configs_and_fail_in_one_line(tmp_path: Path) -> None:
    ok = _cli("deploy", "certs", "--out", str(tmp_path / "c"), "--qubots", "q01", "--san", "router=10.0.0.1")
    assert ok.returncode == 0, ok.stderr
    ok = _cli("deploy", "configs", "--certs", str(tmp_path / "c"), "--qubots", "q01", "--out", str(tmp_path / "z"))
    assert ok.returncode == 0, ok.stderr
    assert {p.name for p in (tmp_path / "z").iterdir()} >= {"router.json5", "qubot-q01.json5", "cli.json5"}
    for bad in (
        ["deploy", "certs", "--out", str(tmp_path / "d"), "--qubots", "Q!"],
        ["deploy", "certs", "--out", str(tmp_path / "d"), "--san", "nobody=1.2.3.4"],
        ["deploy", "configs", "--certs", str(tmp_path / "c"), "--qubots", "q07"],
        ["deploy", "configs"],
        ["deploy", "configs", "--templates", "--out", str(tmp_path / "c" / "ca.pem" / "x")],
        ["deploy", "certs", "--out", str(tmp_path / "c" / "ca.pem" / "x")],
    ):
        r = _cli(*bad)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (bad, r.stderr)


def test_the_shipped_templates_are_what_the_renderer_writes() -> None:
    shipped = ROOT / "deploy" / "security"
    for fname, text in sec.template_configs().items():
        assert (shipped / fname).read_text() == text, (
            f"deploy/security/{fname} is stale: run `qubot-fleet deploy configs --templates --out deploy/security`"
        )
        zenoh.Config.from_file(str(shipped / fname))  # keys checked; files are placeholders


def test_a_router_whose_certificate_is_gone_says_so_in_one_line(certs: Path, tmp_path: Path) -> None:
    import subprocess
    import sys

    from conftest import free_port

    conf = sec.router_config(certs, [sec.tls_endpoint("127.0.0.1", free_port())], qubots=["q01"])
    conf["transport"]["link"]["tls"]["listen_certificate"] = str(tmp_path / "gone.pem")
    path = sec.write_config(tmp_path / "router.json5", conf)
    r = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", "router", "-c", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert r.returncode == 2 and "TLS certificate file" in r.stderr, r.stderr
    assert len([line for line in r.stderr.splitlines() if "error" in line.lower()]) == 1, r.stderr
