"""Secure zenoh configs for a fleet: mutual TLS, user/password, and an access-control policy.

Why this exists: hand-edited JSON5 drifts; zenoh rejects an unknown key at open, but a
policy that is merely wrong fails silently (a denied message is dropped without an error).
Tests, `qubot-fleet deploy configs` and operators all render the configs here, from a
folder of certificates (`make_certs`, in mesh.certs) and a list of ports and qubot ids.

The security model (measured against zenoh 1.10, see deploy/README.md):
- Every process connects only to its host's router over `tls/`, with its own certificate
  (mTLS: the router refuses a link without a certificate signed by the fleet CA).
- Processes never listen and never gossip, so no two of them open a direct link that would
  bypass the router, which is the only place the access-control policy is enforced.
- The router's `access_control` names each process by its certificate's common name
  (and/or its zenoh username) and allows only the flows the wire contract needs.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qubot_fleet.contract.keys import DEFAULT_FLEET, ROOT, check_id
from qubot_fleet.deployment.certs import (  # noqa: F401  (re-exported: one import for users)
    CA_CERT,
    CA_KEY,
    PASSWORDS_FILE,
    USERS_FILE,
    SecurityError,
    _check_name,
    _write_private,
    make_certs,
    read_passwords,
)

ROUTER = "router"
MAINFRAME = "mainframe"
CLI = "cli"
QNET = "qnet"
RECORDER = "recorder"
ROLES = (ROUTER, MAINFRAME, CLI, QNET, RECORDER)
QTX, QRX = "qtx", "qrx"  # qcomm channels into and out of qnet (contract.keys.QUANTUM_TX/RX)


def qubot_name(qubot_id: str) -> str:
    """The certificate common name and zenoh username of a qubot."""
    return f"qubot-{check_id(qubot_id, 'qubot id')}"


def _cert_files(folder: Path, name: str) -> tuple[str, str, str]:
    files = (folder / CA_CERT, folder / f"{name}.pem", folder / f"{name}.key")
    for f in files:
        if not f.is_file():
            raise SecurityError(f"missing {f} (make it with `qubot-fleet deploy certs ... {name}`)")
    ca, cert, key = (str(f.resolve()) for f in files)
    return ca, cert, key


def tls_endpoint(host: str, port: int) -> str:
    if not 0 <= int(port) <= 65535:
        raise SecurityError(f"bad port {port}")
    return f"tls/{host}:{int(port)}"


# --------------------------------------------------------------------------- configs
_QUIET_SCOUTING = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def _usrpwd(folder: Path, name: str) -> dict[str, str]:
    pw = read_passwords(folder)
    if name not in pw:
        raise SecurityError(f"no password for {name!r} in {folder / PASSWORDS_FILE}")
    return {"user": name, "password": pw[name]}


def node_config(
    certs: str | Path,
    name: str,
    connect: list[str],
    mode: str = "client",
    tls: bool = True,
    usrpwd: bool = True,
    wait_for_router: bool | None = None,
) -> dict[str, Any]:
    """The config of one fleet process (`name`: mainframe, recorder, cli, qnet, qubot-<id>).

    A client, talking only through `connect` (its host's router), never listening, never
    gossiping, so all its traffic passes the router's access control. (Measured in zenoh
    1.10.2: a router does not broker between two of its own peers that do not listen, so
    a peer-mode process behind a TLS router would not hear its neighbours.) A daemon waits for its
    router and reconnects after a router restart; the CLI (`wait_for_router=False`,
    the default for `cli`) fails at once when the router is not there.
    """
    folder = Path(certs)
    _check_name(name)
    if not connect:
        raise SecurityError(f"{name}: no router endpoint to connect to")
    wait = (name != CLI) if wait_for_router is None else wait_for_router
    conf: dict[str, Any] = {
        "mode": mode,
        "connect": {
            "endpoints": list(connect),
            "timeout_ms": -1 if wait else 0,
            "exit_on_failure": not wait,
        },
        "listen": {"endpoints": []},
        "scouting": _QUIET_SCOUTING,
        "transport": {"link": {}, "auth": {}},
    }
    if tls:
        ca, cert, key = _cert_files(folder, name)
        conf["transport"]["link"] = {
            "protocols": ["tls"],
            "tls": {
                "root_ca_certificate": ca,
                "connect_certificate": cert,
                "connect_private_key": key,
                # zenoh presents the connect certificate only when mTLS is on (measured).
                "enable_mtls": True,
                "verify_name_on_connect": True,
            },
        }
    if usrpwd:
        conf["transport"]["auth"]["usrpwd"] = _usrpwd(folder, name)
    return conf


def router_config(
    certs: str | Path,
    listen: list[str],
    connect: list[str] | None = None,
    fleet: str = DEFAULT_FLEET,
    qubots: Iterable[str] = (),
    name: str = ROUTER,
    routers: Iterable[str] = (),
    tls: bool = True,
    usrpwd: bool = True,
    acl: bool = True,
    cli_can_watch: bool = True,
) -> dict[str, Any]:
    """A host's router: mTLS listener, the fleet's password dictionary, access control.

    `connect` are the routers of other hosts; `routers` their certificate names (trusted
    with every flow, since each router enforces the policy for its own processes).
    """
    folder = Path(certs)
    _check_name(name)
    if not listen:
        raise SecurityError("router: no listen endpoint")
    conf: dict[str, Any] = {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "connect": {"endpoints": list(connect or [])},
        "scouting": _QUIET_SCOUTING,
        "transport": {"link": {}, "auth": {}},
    }
    if tls:
        ca, cert, key = _cert_files(folder, name)
        conf["transport"]["link"] = {
            "protocols": ["tls"],
            "tls": {
                "root_ca_certificate": ca,
                "listen_certificate": cert,
                "listen_private_key": key,
                "enable_mtls": True,
                "connect_certificate": cert,
                "connect_private_key": key,
                "verify_name_on_connect": True,
            },
        }
    if usrpwd:
        users = folder / USERS_FILE
        if not users.is_file():
            raise SecurityError(f"missing {users} (make it with `qubot-fleet deploy certs`)")
        conf["transport"]["auth"]["usrpwd"] = {**_usrpwd(folder, name), "dictionary_file": str(users.resolve())}
    if acl:
        conf["access_control"] = access_control(
            fleet, qubots, routers=[name, *routers], by_cert=tls, by_user=usrpwd, cli_can_watch=cli_can_watch
        )
    return conf


# --------------------------------------------------------------------------- access control
ALL_MESSAGES = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
]
_WATCH = ["liveliness_query", "declare_liveliness_subscriber"]


@dataclass
class _Policy:
    """Rules for one subject, built up flow by flow."""

    subject: str
    rules: list[dict[str, Any]] = field(default_factory=list)

    def rule(self, permission: str, flow: str, messages: list[str], keys: list[str]) -> _Policy:
        rid = f"{self.subject}-{flow}-{len(self.rules)}"
        self.rules.append(
            {"id": rid, "messages": messages, "flows": [flow], "permission": permission, "key_exprs": keys}
        )
        return self

    def allow(self, flow: str, messages: list[str], keys: list[str]) -> _Policy:
        return self.rule("allow", flow, messages, keys)


def fleet_policies(
    fleet: str,
    qubots: Iterable[str],
    routers: Iterable[str] = (ROUTER,),
    cli_can_watch: bool = True,
) -> list[_Policy]:
    """Who may do what, in the wire contract's terms.

    `ingress` is what a process sends into the router, `egress` what the router hands to it;
    zenoh checks a query's reply against the reply's own key, and a wildcard query against
    each queryable's subject on egress (measured, zenoh 1.10).
    - mainframe: puts task records, its own state and each qubot's traffic directives
      (`qubot/<id>/traffic`), serves `mainframe/**` (the traffic schedule's
      `mainframe/traffic` too), queries bids and assignments, sees everything (its recorder
      subscribes to `qf/<fleet>/**`).
    - recorder (a separate `record` process): sees everything, sends nothing.
    - qubot <id>: puts only under `qubot/<id>/**` and `qcomm/<id>/**` (but never on the
      `qrx` channel, which only qnet delivers; a matching deny beats an allow), serves its own bid and assign,
      reads task records (the mainframe's acknowledgement of its final events) and its own
      traffic directives, queries the traffic schedule (`mainframe/traffic`), asks qnet
      only about its own qubits, and receives only what is addressed to it (never `qtx`:
      a qubit in flight is seen by qnet alone). It is told of the fleet's subscriptions
      (their key expressions, never their data): a publisher declared on a key drops its
      puts while it knows no matching subscriber (zenoh 1.10, measured), so without them
      its state never leaves it, and zenoh checks a declaration by inclusion, so the
      recorder's `qf/<fleet>/**` must pass whole.
    - cli: queries only `mainframe/submit`, `mainframe/tasks`, `mainframe/tasks/**`; with
      `cli_can_watch` it may also read task records, events and states (`status`, `watch`).
    - qnet: relays `qcomm/**`, serves `qnet/**`.
    - other routers: everything (each router polices its own processes).
    Liveliness tokens are visible fleet-wide (who is alive). Other processes' queryable
    declarations are not sent to clients (a client sends every query to its router
    anyway, measured), nor subscriber declarations to any but the qubots (above).
    """
    check_id(fleet, "fleet")
    f = f"{ROOT}/{fleet}"
    everything = f"{f}/**"
    policies = [
        _Policy(r).allow("ingress", ALL_MESSAGES, ["**"]).allow("egress", ALL_MESSAGES, ["**"]) for r in routers
    ]
    mf = _Policy(MAINFRAME)
    mf.allow("ingress", ["put", "delete"], [f"{f}/task/*", f"{f}/mainframe/**", f"{f}/qubot/*/traffic"])
    mf.allow(
        "ingress", ["query"], [f"{f}/qubot/*/bid", f"{f}/qubot/*/bids", f"{f}/qubot/*/assign", f"{f}/mainframe/**"]
    )
    mf.allow("ingress", ["reply", "declare_queryable"], [f"{f}/mainframe/**"])
    mf.allow("ingress", ["liveliness_token"], [f"{f}/mainframe"])
    mf.allow("ingress", ["declare_subscriber", *_WATCH], [everything])
    mf.allow("egress", ALL_MESSAGES, [everything])
    policies.append(mf)

    rec = _Policy(RECORDER)
    rec.allow("ingress", ["declare_subscriber", *_WATCH], [everything])
    rec.allow("egress", ["put", "delete", "liveliness_token"], [everything])
    policies.append(rec)

    cli = _Policy(CLI)
    task_keys = [f"{f}/mainframe/submit", f"{f}/mainframe/tasks", f"{f}/mainframe/tasks/**"]
    cli.allow("ingress", ["query"], task_keys)
    cli.allow("egress", ["reply"], task_keys)
    cli.allow("egress", ["liveliness_token"], [everything])
    if cli_can_watch:
        seen = [f"{f}/task/*", f"{f}/qubot/*/state", f"{f}/qubot/*/event", f"{f}/mainframe/state"]
        cli.allow("ingress", ["declare_subscriber"], seen)
        cli.allow("egress", ["put", "delete"], seen)
        cli.allow("ingress", _WATCH, [everything])
    policies.append(cli)

    qnet = _Policy(QNET)
    qnet.allow("ingress", ALL_MESSAGES, [f"{f}/qcomm/**", f"{f}/qnet", f"{f}/qnet/**"])
    qnet.allow("ingress", _WATCH, [everything])
    qnet.allow("egress", ALL_MESSAGES, [f"{f}/qcomm/**", f"{f}/qnet", f"{f}/qnet/**"])
    qnet.allow("egress", ["liveliness_token"], [everything])
    policies.append(qnet)

    for qid in qubots:
        own = f"{f}/qubot/{check_id(qid, 'qubot id')}"
        q = _Policy(qubot_name(qid))
        q.allow("ingress", ["put", "delete", "reply", "declare_queryable", "liveliness_token"], [own, f"{own}/**"])
        q.allow("ingress", ["put"], [f"{f}/qcomm/{qid}/**"])
        q.rule("deny", "ingress", ["put"], [f"{f}/qcomm/*/*/{QRX}"])
        q.rule("deny", "ingress", ["put"], [f"{own}/traffic"])  # its directives are the mainframe's word
        q.allow("ingress", ["declare_subscriber"], [f"{f}/qcomm/*/{qid}/**", f"{f}/task/*", f"{own}/traffic"])
        q.allow("ingress", ["query"], [f"{f}/qnet/ops/{qid}", f"{f}/mainframe/traffic"])
        q.allow("egress", ["reply"], [f"{f}/qnet/ops/{qid}", f"{f}/mainframe/traffic"])
        q.allow("egress", ["declare_subscriber"], [everything])  # so its publishers publish (above)
        q.allow("ingress", _WATCH, [everything])
        q.allow("egress", ["query"], [f"{own}/**", f"{f}/qubot/*/bid", f"{f}/qubot/*/bids"])
        q.allow(
            "egress", ["put"], [f"{f}/qcomm/*/{qid}/**", f"{f}/task/*", f"{own}/traffic"]
        )  # task records: its outbox's acks
        q.rule("deny", "egress", ["put"], [f"{f}/qcomm/*/*/{QTX}"])  # a qubit in flight is qnet's
        q.allow("egress", ["liveliness_token"], [everything])
        policies.append(q)
    return policies


def access_control(
    fleet: str = DEFAULT_FLEET,
    qubots: Iterable[str] = (),
    routers: Iterable[str] = (ROUTER,),
    by_cert: bool = True,
    by_user: bool = True,
    cli_can_watch: bool = True,
) -> dict[str, Any]:
    """The router's `access_control` block: default deny, one subject per process.

    A subject names its process by certificate common name and/or zenoh username; with
    both, zenoh requires both to match (a stolen password alone is not enough).
    """
    if not (by_cert or by_user):
        raise SecurityError("access control needs certificates or usernames to name processes")
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    routers = list(routers)
    for p in fleet_policies(fleet, qubots, routers, cli_can_watch):
        subject: dict[str, Any] = {"id": p.subject}
        if by_cert:
            subject["cert_common_names"] = [p.subject]
        # A router that dialled us logged in with its password, but one we dialled did not:
        # on our side of that link there is no username, so routers are named by certificate.
        if by_user and not (by_cert and p.subject in routers):
            subject["usernames"] = [p.subject]
        subjects.append(subject)
        rules += p.rules
        policies.append({"id": f"{p.subject}-policy", "rules": [r["id"] for r in p.rules], "subjects": [p.subject]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


# --------------------------------------------------------------------------- files
def to_json5(conf: dict[str, Any], comment: str = "") -> str:
    """JSON is valid JSON5; a leading comment says where the file came from."""
    head = "".join(f"// {line}\n" for line in comment.splitlines()) if comment else ""
    return head + json.dumps(conf, indent=2) + "\n"


def write_config(path: str | Path, conf: dict[str, Any], comment: str = "") -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    _write_private(out, to_json5(conf, comment))  # holds a password: owner-only
    return out


TEMPLATE_CERTS = "/etc/qubot-fleet/certs"
TEMPLATE_PASSWORD = "CHANGE-ME"


def template_configs(qubots: Iterable[str] = ("q01", "q02"), port: int = 7447) -> dict[str, str]:
    """Readable example configs (deploy/security/*.json5): the real renderer's output with
    the certificate folder as /etc/qubot-fleet/certs and every password `CHANGE-ME`."""
    import tempfile

    qubots = list(qubots)
    with tempfile.TemporaryDirectory() as tmp:
        names = [ROUTER, MAINFRAME, CLI, *(qubot_name(q) for q in qubots)]
        make_certs(tmp, names, days=1)
        secret = read_passwords(tmp)
        local = [tls_endpoint("127.0.0.1", port)]
        confs = {
            "router.json5": (
                router_config(tmp, [tls_endpoint("0.0.0.0", port)], qubots=qubots),
                "A host's zenoh router: mTLS, passwords, access control.",
            ),
            "mainframe.json5": (node_config(tmp, MAINFRAME, local), "The mainframe, a client of its host's router."),
            "cli.json5": (node_config(tmp, CLI, local), "The task CLI: gives up at once without a router."),
            f"qubot-{qubots[0]}.json5": (node_config(tmp, qubot_name(qubots[0]), local), "One qubot."),
        }
        out = {}
        for fname, (conf, what) in confs.items():
            text = to_json5(conf, f"{what}\nExample only: render real ones with `qubot-fleet deploy configs`.")
            text = text.replace(str(Path(tmp).resolve()), TEMPLATE_CERTS)
            for pw in secret.values():
                text = text.replace(json.dumps(pw), json.dumps(TEMPLATE_PASSWORD))
            out[fname] = text
    return out
