"""The fleet's certificate authority: one CA, one certificate + key + password per process.

Why separate from the configs: making keys needs `cryptography` (the `test` extra, or any
admin machine), while rendering and running configs does not. The security model that
uses these files is in `qubot_fleet.deployment.security` and deploy/README.md.
"""

from __future__ import annotations

import datetime as _dt
import ipaddress
import json
import os
import secrets
from collections.abc import Iterable
from pathlib import Path

from qubot_fleet.contract.keys import check_id

CA_CERT = "ca.pem"
CA_KEY = "ca.key"
USERS_FILE = "users.txt"
PASSWORDS_FILE = "passwords.json"


class SecurityError(ValueError):
    """A missing certificate, a bad name or a bad endpoint: the message names it."""


def _check_name(name: str) -> str:
    check_id(name, "certificate name")
    return name


def make_certs(
    folder: str | Path,
    names: Iterable[str],
    hosts: dict[str, list[str]] | None = None,
    days: int = 825,
    passwords: bool = True,
) -> list[Path]:
    """Make (or reuse) a CA in `folder` and one certificate + key per name, signed by it.

    Every certificate is valid for both TLS server and client use (a router listens and
    also connects to other routers) and names `localhost`, `127.0.0.1` and any extra
    `hosts[name]` (DNS names or IP addresses other hosts use to reach it). An existing CA
    is reused so new qubots can be added later; existing leaf files are replaced.
    With `passwords`, each name also gets a random zenoh password (users.txt is the
    router's dictionary file; passwords.json is read back by `node_config`).
    """
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec, rsa
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    names = [_check_name(n) for n in names]
    if not names:
        raise SecurityError("no certificate names given")
    hosts = hosts or {}
    now = _dt.datetime.now(_dt.UTC) - _dt.timedelta(minutes=5)

    def write_key(path: Path, key: ec.EllipticCurvePrivateKey | rsa.RSAPrivateKey) -> None:
        data = key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(data)

    ca_cert_path, ca_key_path = out / CA_CERT, out / CA_KEY
    if ca_cert_path.exists() != ca_key_path.exists():
        have, lack = (ca_cert_path, ca_key_path) if ca_cert_path.exists() else (ca_key_path, ca_cert_path)
        raise SecurityError(f"{have} is there but {lack} is not: restore it, or use an empty folder for a new CA")
    if ca_cert_path.exists():
        try:
            ca_cert = x509.load_pem_x509_certificate(ca_cert_path.read_bytes())
            loaded = serialization.load_pem_private_key(ca_key_path.read_bytes(), None)
        except (ValueError, TypeError) as exc:
            raise SecurityError(f"cannot read the CA in {out}: {exc}") from None
        if not isinstance(loaded, ec.EllipticCurvePrivateKey | rsa.RSAPrivateKey):
            # the leaves are signed with SHA-256: an EC or RSA CA key can, others (DH, X25519, Ed25519) cannot
            raise SecurityError(f"{ca_key_path} is a {type(loaded).__name__}: the CA key must be EC or RSA")
        ca_key: ec.EllipticCurvePrivateKey | rsa.RSAPrivateKey = loaded
    else:
        ca_key = ec.generate_private_key(ec.SECP256R1())
        ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "qubot-fleet CA")])
        ca_cert = (
            x509.CertificateBuilder()
            .subject_name(ca_name)
            .issuer_name(ca_name)
            .public_key(ca_key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now)
            .not_valid_after(now + _dt.timedelta(days=max(days, 1) * 2))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(
                x509.KeyUsage(False, False, False, False, False, True, True, False, False),
                critical=True,
            )
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256())
        )
        write_key(ca_key_path, ca_key)
        ca_cert_path.write_bytes(ca_cert.public_bytes(serialization.Encoding.PEM))

    written = [ca_cert_path]
    for name in names:
        key = ec.generate_private_key(ec.SECP256R1())
        alt: list[x509.GeneralName] = [
            x509.DNSName(name),
            x509.DNSName("localhost"),
            x509.IPAddress(ipaddress.ip_address("127.0.0.1")),
        ]
        for host in hosts.get(name, []):
            try:
                alt.append(x509.IPAddress(ipaddress.ip_address(host)))
            except ValueError:
                alt.append(x509.DNSName(host))
        cert = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
            .issuer_name(ca_cert.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now)
            .not_valid_after(now + _dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.KeyUsage(True, False, True, False, False, False, False, False, False),
                critical=True,
            )
            .add_extension(
                x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                critical=False,
            )
            .add_extension(x509.SubjectAlternativeName(alt), critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256())
        )
        (out / f"{name}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        write_key(out / f"{name}.key", key)
        written += [out / f"{name}.pem", out / f"{name}.key"]

    if passwords:
        pw_path = out / PASSWORDS_FILE
        known: dict[str, str] = read_passwords(out) if pw_path.exists() else {}
        for name in names:
            known.setdefault(name, secrets.token_urlsafe(18))
        _write_private(pw_path, json.dumps(known, indent=2, sort_keys=True) + "\n")
        _write_private(out / USERS_FILE, "".join(f"{u}:{p}\n" for u, p in sorted(known.items())))
        written += [pw_path, out / USERS_FILE]
    return written


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)


def read_passwords(folder: str | Path) -> dict[str, str]:
    path = Path(folder) / PASSWORDS_FILE
    if not path.is_file():
        raise SecurityError(f"no {PASSWORDS_FILE} in {folder} (make it with `qubot-fleet deploy certs`)")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise SecurityError(f"{path}: not JSON ({e})") from None
    if not isinstance(data, dict) or not all(isinstance(v, str) for v in data.values()):
        raise SecurityError(f"{path}: expected an object of name -> password")
    return data
