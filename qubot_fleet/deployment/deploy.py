"""What `qubot-fleet deploy` writes for a secure multi-host fleet: the certificate names,
one host's zenoh configs, and its systemd environment files.

Why here: the choices (which processes a host runs, which certificate each needs, what
goes in an env file) come from the manifest or from flags alike, and are the same for
every caller. A plan that cannot be written raises `DeployError`, one line, naming the
flag that would fix it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from qubot_fleet.deployment import security as sec
from qubot_fleet.deployment.manifest import FleetManifest, load_manifest


class DeployError(ValueError):
    """A deploy plan that cannot be written: one line for the user."""


def _host(m: FleetManifest, host: str | None) -> str:
    host = host or (next(iter(m.hosts)) if len(m.hosts) == 1 else None)
    if host is None:
        raise DeployError(f"--host is required: the manifest has hosts {', '.join(m.hosts)}")
    m.qubots_on(host)  # checks the host name
    return host


# ---- certificates --------------------------------------------------------------------------


def cert_plan(
    manifest: str | None, out: str | None, routers: list[str] | None, qubots: list[str], sans: list[str]
) -> tuple[list[str], dict[str, list[str]], Path]:
    """(certificate names, extra host names per certificate, folder): from the manifest's
    hosts, or routers + the fixed processes + one per qubot; `sans` are NAME=HOST[,HOST]."""
    hosts: dict[str, list[str]] = {}
    folder = Path(out) if out else None
    if manifest:
        m = load_manifest(manifest)
        names = m.certificate_names()
        for host, spec in m.hosts.items():
            hosts[m.router_name(host)] = list(spec.addresses)
        if folder is None and m.security is not None:
            folder = m.resolve(m.security.certs)
    else:
        fixed = [sec.MAINFRAME, sec.CLI, sec.QNET, sec.RECORDER]
        names = [*(routers or [sec.ROUTER]), *fixed, *(sec.qubot_name(q) for q in qubots)]
    for item in sans:
        name, sep, value = item.partition("=")
        if not sep or not value:
            raise DeployError(f"--san {item!r}: expected NAME=HOST[,HOST]")
        if name not in names:
            raise DeployError(f"--san {item!r}: no certificate named {name!r} (names: {', '.join(names)})")
        hosts.setdefault(name, []).extend(h for h in value.split(",") if h)
    return names, hosts, folder or Path("certs")


# ---- zenoh configs -------------------------------------------------------------------------


@dataclass
class ConfigPlan:
    """One host's router and process configs: where, for which fleet, how secured."""

    certs: Path | None
    out: Path | None
    fleet: str
    qubots: list[str]
    router: str
    routers: list[str]
    listen: list[str]
    connect: list[str]
    local: str
    names: list[str]
    tls: bool = True
    usrpwd: bool = True
    acl: bool = True
    cli_can_watch: bool = True
    notes: list[str] = field(default_factory=list)


def config_plan_from_manifest(
    manifest: str, host: str | None, certs: str | None, out: str | None, tls: bool, usrpwd: bool, acl: bool
) -> ConfigPlan:
    """The plan for one manifest host; the manifest's [security] can only turn things off."""
    m = load_manifest(manifest)
    host = _host(m, host)
    s = m.security
    if s is not None:
        tls, usrpwd, acl = s.tls and tls, s.passwords and usrpwd, s.access_control and acl
    cert_dir = Path(certs) if certs else (m.resolve(s.certs) if s else None)
    names = [sec.CLI, sec.RECORDER]
    names += [sec.MAINFRAME] if m.runs_mainframe(host) else []
    names += [sec.QNET] if m.runs_qnet(host) else []
    names += [sec.qubot_name(q.id) for q in m.qubots_on(host)]
    return ConfigPlan(
        certs=cert_dir,
        out=Path(out) if out else (m.configs_dir() or cert_dir),
        fleet=m.fleet,
        qubots=[q.id for q in m.qubots],
        router=m.router_name(host),
        routers=[m.router_name(h) for h in m.hosts if h != host],
        listen=m.hosts[host].listen,
        connect=m.hosts[host].connect,
        local=m.local_endpoint(host),
        names=names,
        tls=tls,
        usrpwd=usrpwd,
        acl=acl,
    )


def config_plan_from_flags(
    certs: str | None,
    out: str | None,
    fleet: str,
    qubots: list[str],
    listen: list[str],
    connect: list[str],
    tls: bool,
    usrpwd: bool,
    acl: bool,
) -> ConfigPlan:
    """The plan for one host without a manifest: a router listening on `listen` (default
    loopback 7447) and every fixed process plus one per qubot."""
    if not certs:
        raise DeployError("give --manifest FILE or --certs DIR")
    listen = listen or [("tls" if tls else "tcp") + "/127.0.0.1:7447"]
    qubot_names = [sec.qubot_name(q) for q in qubots]
    return ConfigPlan(
        certs=Path(certs),
        out=Path(out or certs),
        fleet=fleet,
        qubots=list(qubots),
        router=sec.ROUTER,
        routers=[],
        listen=listen,
        connect=connect,
        local=listen[0].replace("0.0.0.0", "127.0.0.1").replace("[::]", "127.0.0.1"),
        names=[sec.MAINFRAME, sec.CLI, sec.QNET, sec.RECORDER, *qubot_names],
        tls=tls,
        usrpwd=usrpwd,
        acl=acl,
    )


def write_configs(p: ConfigPlan) -> list[Path]:
    """The router's config and one per process, each with a comment saying how to use it."""
    if p.out is None:
        raise DeployError("no output folder: give --out DIR")
    if p.certs is None and (p.tls or p.usrpwd):
        raise DeployError("no certificate folder: give --certs DIR or a [security] table in the manifest")
    if not (p.tls or p.usrpwd) and p.acl:
        raise DeployError("access control needs TLS or passwords to tell processes apart (or give --no-acl)")
    how = ", ".join(k for k, on in (("tls", p.tls), ("usrpwd", p.usrpwd), ("acl", p.acl)) if on) or "no security"
    certs = p.certs or "."
    router = sec.router_config(
        certs,
        p.listen,
        p.connect,
        fleet=p.fleet,
        qubots=p.qubots,
        name=p.router,
        routers=p.routers,
        tls=p.tls,
        usrpwd=p.usrpwd,
        acl=p.acl,
        cli_can_watch=p.cli_can_watch,
    )
    run_router = f"zenoh router {p.router} of fleet {p.fleet} ({how}); run: qubot-fleet router -c THIS_FILE"
    written = [sec.write_config(p.out / f"{p.router}.json5", router, run_router)]
    for name in p.names:
        conf = sec.node_config(certs, name, [p.local], tls=p.tls, usrpwd=p.usrpwd)
        note = f"{name} of fleet {p.fleet} ({how}); pass with -c THIS_FILE"
        written.append(sec.write_config(p.out / f"{name}.json5", conf, note))
    return written


def write_templates(out: Path) -> list[Path]:
    """The example configs (placeholder paths and passwords) shipped in deploy/security/."""
    written = []
    for fname, text in sec.template_configs().items():
        path = out / fname
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)
    return written


# ---- systemd env files ---------------------------------------------------------------------


def _words(args: list[str], what: str) -> str:
    for a in args:
        if not a or any(c.isspace() or c in "\"'\\$" for c in a):
            raise DeployError(
                f"{what}: argument {a!r} cannot be passed through a systemd env file (spaces, quotes or $)"
            )
    return " ".join(args)


def write_units(manifest: str, host: str | None, out: Path, configs: str | None) -> tuple[list[Path], list[str]]:
    """fleet.env and one qubot-<id>.env for the host; (files written, units to enable).
    The unit templates (deploy/systemd/) are fixed: what differs per host is here."""
    m = load_manifest(manifest)
    host = _host(m, host)
    folder = configs or (m.configs_dir() if m.security else None)
    if folder is None:
        raise DeployError("the manifest has no [security] table: give --configs DIR (rendered by `deploy configs`)")
    out.mkdir(parents=True, exist_ok=True)
    fleet_env = [
        f"# qubot-fleet {m.fleet}, host {host} (from {m.source})",
        f"QF_FLEET={m.fleet}",
        f"QF_CONFIGS={folder}",
        f"QF_ROUTER={m.router_name(host)}",
        f"QF_MAP={m.map_ref(m.world)}",
    ]
    units = ["qubot-fleet-router"]
    if m.runs_mainframe(host):
        fleet_env.append(f"QF_MAINFRAME_ARGS={_words(m.mainframe.args, 'mainframe')}")
        units.append("qubot-fleet-mainframe")
    if m.runs_qnet(host):
        fleet_env.append(f"QF_QNET_ARGS={_words(m.qnet.args, 'qnet')}")
        units.append("qubot-fleet-qnet")
    written = [out / "fleet.env"]
    written[0].write_text("\n".join(fleet_env) + "\n")
    for q in m.qubots_on(host):
        argv = m.qubot_argv(q)[3:]  # after `qubot --id <id>`: the unit passes the id itself
        path = out / f"qubot-{q.id}.env"
        path.write_text(f"# qubot {q.id} on {host}\nQF_QUBOT_ARGS={_words(argv, f'qubot {q.id}')}\n")
        written.append(path)
        units.append(f"qubot@{q.id}")
    return written, units
