"""The fleet manifest: one file that says which hosts, routers and processes make a fleet.

Why a file: a fleet across hosts is started by several `launch --manifest FILE --host H`
runs (or systemd units), and they must agree on ids, start cells, endpoints and
certificates. Everything is checked on load (ids, hosts, endpoints, start cells against
the map), and a problem is one line naming the file and the field, never a traceback.

Format: TOML (`.toml`) or JSON (`.json`); see deploy/fleet.example.toml.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from qubot_fleet.contract.messages import ID_PATTERN

__all__ = [
    "FleetManifest",
    "HostSpec",
    "MainframeSpec",
    "ManifestError",
    "QnetSpec",
    "QubotSpec",
    "SecuritySpec",
    "apply_manifest",
    "load_manifest",
    "parse_manifest",
    "pick_host",
]

_ID_RE = re.compile(ID_PATTERN)
_ENDPOINT_RE = re.compile(r"^(tcp|tls|udp|quic|ws)/(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")
_ANY_HOST = {"0.0.0.0", "[::]", "*"}


class ManifestError(ValueError):
    """A manifest that cannot be used; the message is one line: file, field, problem."""


def _check_id(value: str, what: str) -> str:
    if not _ID_RE.match(value):
        raise ValueError(f"invalid {what} {value!r}: must match {ID_PATTERN}")
    return value


def _check_endpoint(value: str) -> str:
    m = _ENDPOINT_RE.match(value)
    if not m or not 0 < int(m.group(3)) <= 65535:
        raise ValueError(f"invalid endpoint {value!r}: expected PROTO/HOST:PORT, e.g. tls/192.0.2.10:7447")
    return value


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class HostSpec(_Model):
    """One machine: its router's listen endpoints and the other hosts' routers it dials."""

    listen: list[str] = Field(min_length=1)
    connect: list[str] = Field(default_factory=list)
    # Names or addresses other hosts use to reach this one (certificate subject names).
    addresses: list[str] = Field(default_factory=list)

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints(cls, v: list[str]) -> list[str]:
        return [_check_endpoint(e) for e in v]


class MainframeSpec(_Model):
    host: str | None = None
    db: Path | None = None
    record: Path | None = None
    args: list[str] = Field(default_factory=list)


class QnetSpec(_Model):
    enabled: bool = True
    host: str | None = None
    args: list[str] = Field(default_factory=list)


class QubotSpec(_Model):
    id: str
    host: str | None = None
    start: tuple[int, int] | None = None
    map: str | None = None
    rate: float | None = Field(default=None, gt=0)
    seed: int | None = None
    args: list[str] = Field(default_factory=list)

    @field_validator("id")
    @classmethod
    def _id(cls, v: str) -> str:
        return _check_id(v, "qubot id")


class SecuritySpec(_Model):
    """Where the certificates are (`qubot-fleet deploy certs`) and what the routers demand."""

    certs: Path
    configs: Path | None = None  # rendered zenoh configs (`deploy configs`); default: `certs`
    tls: bool = True
    passwords: bool = True
    access_control: bool = True


class FleetManifest(_Model):
    fleet: str = "default"
    world: str = "rooms_with_corridor"
    rate: float = Field(default=10.0, gt=0)
    seed: int = 0
    hosts: dict[str, HostSpec] = Field(min_length=1)
    mainframe: MainframeSpec = Field(default_factory=MainframeSpec)
    qnet: QnetSpec = Field(default_factory=QnetSpec)
    qubots: list[QubotSpec] = Field(default_factory=list)
    security: SecuritySpec | None = None
    source: Path | None = None  # the file it was read from (set by the loader)

    @field_validator("fleet")
    @classmethod
    def _fleet(cls, v: str) -> str:
        return _check_id(v, "fleet")

    @field_validator("hosts")
    @classmethod
    def _host_names(cls, v: dict[str, HostSpec]) -> dict[str, HostSpec]:
        for name in v:
            _check_id(name, "host name")
        return v

    @model_validator(mode="after")
    def _consistent(self) -> FleetManifest:
        names = list(self.hosts)
        only = names[0] if len(names) == 1 else None

        def known(host: str | None, what: str) -> None:
            if host is None and only is None:
                raise ValueError(f"{what}: `host` is required when the manifest has several hosts ({', '.join(names)})")
            if host is not None and host not in self.hosts:
                raise ValueError(f"{what}: unknown host {host!r} (hosts: {', '.join(names)})")

        known(self.mainframe.host, "mainframe")
        if self.qnet.enabled:
            known(self.qnet.host, "qnet")
        seen: set[str] = set()
        for q in self.qubots:
            if q.id in seen:
                raise ValueError(f"qubots: id {q.id!r} appears twice")
            seen.add(q.id)
            known(q.host, f"qubot {q.id}")
        if self.security is not None and self.security.tls:
            plain = [e for h in self.hosts.values() for e in (*h.listen, *h.connect) if not e.startswith("tls/")]
            if plain:
                raise ValueError(f"security.tls is on but endpoint {plain[0]!r} is not tls/: it would bypass TLS")
        return self

    # ------------------------------------------------------------------ queries
    def host_of(self, spec: MainframeSpec | QnetSpec | QubotSpec) -> str:
        return spec.host or next(iter(self.hosts))

    def qubots_on(self, host: str) -> list[QubotSpec]:
        self._known_host(host)
        return [q for q in self.qubots if self.host_of(q) == host]

    def runs_mainframe(self, host: str) -> bool:
        return self.host_of(self.mainframe) == self._known_host(host)

    def runs_qnet(self, host: str) -> bool:
        return self.qnet.enabled and self.host_of(self.qnet) == self._known_host(host)

    def local_endpoint(self, host: str) -> str:
        """Where processes on `host` reach its router: the first listen endpoint, on loopback
        when the router listens on every interface."""
        ep = self.hosts[self._known_host(host)].listen[0]
        proto, rest = ep.split("/", 1)
        addr, port = rest.rsplit(":", 1)
        return f"{proto}/127.0.0.1:{port}" if addr in _ANY_HOST else ep

    def certificate_names(self) -> list[str]:
        """Every certificate the fleet needs: one router per host, then the processes."""
        routers = [self.router_name(h) for h in self.hosts]
        return [*routers, "mainframe", "cli", "qnet", "recorder", *(f"qubot-{q.id}" for q in self.qubots)]

    def router_name(self, host: str) -> str:
        """A host's router certificate name: `router` with one host, else `router-<host>`."""
        return "router" if len(self.hosts) == 1 else f"router-{self._known_host(host)}"

    def configs_dir(self) -> Path | None:
        """Where `deploy configs` writes and `launch` reads the zenoh configs (None: no security)."""
        if self.security is None:
            return None
        return self.resolve(self.security.configs or self.security.certs)

    def config_path(self, name: str) -> Path | None:
        """The rendered zenoh config of process `name` (`router-alpha`, `mainframe`,
        `qubot-q01`, ...) for `-c`, or None for a fleet without a security table."""
        folder = self.configs_dir()
        return None if folder is None else folder / f"{name}.json5"

    def qubot_argv(self, qubot: QubotSpec) -> list[str]:
        """`qubot-fleet qubot ...` arguments for one qubot, without the mesh flags."""
        index = self.qubots.index(qubot)
        argv = [
            "qubot",
            "--id",
            qubot.id,
            "--fleet",
            self.fleet,
            "--map",
            self.map_ref(qubot.map or self.world),
            "--rate",
            f"{qubot.rate or self.rate:g}",
            "--seed",
            str(qubot.seed if qubot.seed is not None else self.seed + index + 1),
        ]
        if qubot.start is not None:
            argv += ["--start", f"{qubot.start[0]},{qubot.start[1]}"]
        return argv + list(qubot.args)

    def mainframe_argv(self) -> list[str]:
        argv = ["mainframe", "--fleet", self.fleet]
        db, record = self.resolve(self.mainframe.db), self.resolve(self.mainframe.record)
        if db is not None:
            argv += ["--db", str(db)]
        if record is not None:
            argv += ["--record", str(record), "--map", self.map_ref(self.world)]
        return argv + list(self.mainframe.args)

    def qnet_argv(self) -> list[str]:
        return ["qnet", "--fleet", self.fleet, *self.qnet.args]

    def map_ref(self, ref: str) -> str:
        """A map as the processes need it: a file beside the manifest becomes an absolute
        path; anything else (a shipped world's name, an absolute path) is left as it is."""
        if self.source is not None and not Path(ref).is_absolute() and (self.source.parent / ref).is_file():
            return str((self.source.parent / ref).resolve())
        return ref

    def resolve(self, path: Path | None) -> Path | None:
        """A path from the manifest, relative to the manifest's own folder."""
        if path is None or path.is_absolute() or self.source is None:
            return path
        return (self.source.parent / path).resolve()

    def plan_kwargs(self, host: str) -> dict[str, Any]:
        """Keyword arguments for the launcher's FleetPlan for the processes on `host`."""
        qs = self.qubots_on(host)
        return {
            "fleet": self.fleet,
            "world": self.world,
            "rate": self.rate,
            "seed": self.seed,
            "endpoint": self.local_endpoint(host),
            "db": self.resolve(self.mainframe.db) if self.runs_mainframe(host) else None,
            "record": self.resolve(self.mainframe.record) if self.runs_mainframe(host) else None,
            "qnet": self.runs_qnet(host),
            "qubots": len(qs),
            "qubot_ids": [q.id for q in qs],
            "starts": {q.id: q.start for q in qs if q.start is not None},
        }

    def _known_host(self, host: str) -> str:
        if host not in self.hosts:
            raise ManifestError(f"{self.source or 'manifest'}: no host {host!r} (hosts: {', '.join(self.hosts)})")
        return host


def _format(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:3]:
        loc = ".".join(str(x) for x in err["loc"]) or "(top level)"
        msg = err["msg"].removeprefix("Value error, ")
        parts.append(f"{loc}: {msg}")
    more = len(exc.errors()) - 3
    return "; ".join(parts) + (f"; and {more} more" if more > 0 else "")


def _check_starts(manifest: FleetManifest, name: str) -> None:
    """Start cells must be free cells of each qubot's map (maps are loaded once each)."""
    from qubot_fleet.world.grid import MapError, load_world

    worlds: dict[str, Any] = {}
    for q in manifest.qubots:
        ref = q.map or manifest.world
        if ref not in worlds:
            path = Path(ref)
            if manifest.source is not None and not path.is_absolute() and (manifest.source.parent / path).is_file():
                path = manifest.source.parent / path
            try:
                worlds[ref] = load_world(path if path.is_file() else ref)
            except (MapError, OSError, ValueError, KeyError) as exc:
                raise ManifestError(f"{name}: qubot {q.id}: map {ref!r}: {exc}") from None
        world = worlds[ref]
        if q.start is not None and not world.is_free(tuple(q.start)):
            raise ManifestError(f"{name}: qubot {q.id}: start {list(q.start)} is not a free cell of map {ref!r}")


def parse_manifest(data: Any, source: Path | None = None, check_maps: bool = True) -> FleetManifest:
    """Validate an already-parsed manifest (a dict from TOML or JSON)."""
    name = str(source) if source else "manifest"
    if not isinstance(data, dict):
        raise ManifestError(f"{name}: expected a table/object at the top level")
    try:
        manifest = FleetManifest.model_validate({**data, "source": source})
    except ValidationError as exc:
        raise ManifestError(f"{name}: {_format(exc)}") from None
    if check_maps:
        _check_starts(manifest, name)
    return manifest


def load_manifest(path: str | Path, check_maps: bool = True) -> FleetManifest:
    """Read and check a fleet manifest (`.toml` or `.json`); `ManifestError` on any problem."""
    p = Path(path)
    if not p.is_file():
        raise ManifestError(f"{p}: manifest file not found")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ManifestError(f"{p}: cannot read: {exc}") from None
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            data = tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        kind = "JSON" if p.suffix.lower() == ".json" else "TOML"
        raise ManifestError(f"{p}: not valid {kind}: {exc}") from None
    return parse_manifest(data, p.resolve(), check_maps)


def pick_host(manifest: FleetManifest, host: str | None = None) -> str:
    """The host to act for: the one named, the only one, or the one named like this machine."""
    import socket

    if host is not None:
        return manifest._known_host(host)
    if len(manifest.hosts) == 1:
        return next(iter(manifest.hosts))
    me = socket.gethostname().split(".")[0].lower()
    if me in manifest.hosts:
        return me
    raise ManifestError(
        f"{manifest.source or 'manifest'}: which host is this? hosts are "
        f"{', '.join(manifest.hosts)} and this machine is {me!r}"
    )


def apply_manifest(plan: Any, path: str | Path, host: str | None = None) -> Any:
    """The launcher's FleetPlan for this host, with what the manifest says put over `plan`.

    Keeps `plan`'s ledger and recording paths when the manifest names none. Raises
    ManifestError for what a FleetPlan cannot carry yet (TLS configs, per-qubot map/rate/
    seed/args, a host without the mainframe) rather than silently launching something else;
    such fleets start with `deploy units` + systemd, or from `qubot_argv`/`config_path`.
    """
    import dataclasses

    m = load_manifest(path)
    h = pick_host(m, host)
    fields = {f.name for f in dataclasses.fields(plan)}
    missing = []
    if m.security is not None and "configs" not in fields:
        missing.append("TLS/password configs ([security])")
    custom = [q.id for q in m.qubots_on(h) if q.map or q.rate or q.seed is not None or q.args]
    if custom and "qubot_args" not in fields:
        missing.append(f"per-qubot map/rate/seed/args (qubots {', '.join(custom)})")
    if not m.runs_mainframe(h):
        missing.append(f"a host without the mainframe ({h})")
    if missing:
        raise ManifestError(f"{m.source}: `launch` cannot start this yet: {'; '.join(missing)}")
    kw = {k: v for k, v in m.plan_kwargs(h).items() if k in fields}
    for key in ("db", "record"):
        if kw.get(key) is None:
            kw.pop(key, None)
    if "extra_mainframe" in fields:
        kw["extra_mainframe"] = [*plan.extra_mainframe, *m.mainframe.args]
    return dataclasses.replace(plan, **kw)
