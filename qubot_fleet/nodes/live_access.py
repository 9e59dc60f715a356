"""What the Foxglove live view exposes, and to whom: the operator's rules, checked at start.

Why a module of its own: the live view is a second door into the fleet beside the zenoh
router, and the router's access control does not guard it. The Foxglove SDK's server
(0.30) can serve `wss://` with a certificate of ours, but it cannot authenticate a
client: it takes no client certificates and no credentials, and tells a service handler
only the client's number. So:

- Watching: whoever reaches the port sees every channel of the recording (states,
  sensors, task records, exchanges, the log). The server binds to loopback unless told
  otherwise; another address needs TLS (`--foxglove-tls CERT KEY`), so the stream is not
  readable on the wire. On a secure mesh (a zenoh config with TLS or passwords) any local
  user could watch what the access control keeps from them, so the view is refused there
  unless the operator accepts exactly that (`--foxglove-open-view`).
- Calling (submit, cancel, retry): off unless the operator gives a token file
  (`--foxglove-token-file`, owner-only, at least 16 characters). Each call must carry
  `"token"` in its JSON request; it is compared in constant time and removed before the
  call goes on, so no token is ever recorded. Every call, allowed or refused, is logged
  and written to the recording's log with its origin (the Foxglove client's number).
"""

from __future__ import annotations

import hmac
import json
import logging
import os
import stat
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger("qubot_fleet.live")

LOOPBACK = frozenset({"127.0.0.1", "::1", "localhost"})
MIN_TOKEN = 16


class LiveAccessError(ValueError):
    """The live view's settings do not hold; the text is one line for the user."""


@dataclass(frozen=True)
class LiveAccess:
    token: str | None = None  # calls are served only with one
    tls_cert: bytes | None = None
    tls_key: bytes | None = None
    open_view: bool = False  # on a secure mesh: the operator accepts an unauthenticated view

    @property
    def calls(self) -> bool:
        return self.token is not None

    @property
    def scheme(self) -> str:
        return "wss" if self.tls_cert is not None else "ws"

    def check(self, host: str, secure_mesh: bool) -> None:
        """Refuse settings that would expose more than the operator asked for."""
        if host not in LOOPBACK and self.tls_cert is None:
            raise LiveAccessError(
                f"--foxglove {host}: a live view off loopback needs --foxglove-tls CERT KEY (wss), "
                "or serve it on 127.0.0.1"
            )
        if secure_mesh and not self.open_view:
            raise LiveAccessError(
                "--foxglove on a secure mesh: the Foxglove server cannot authenticate viewers, so anyone who "
                "reaches the port would see what the access control hides; add --foxglove-open-view to accept "
                "that, or leave the live view off"
            )

    def server_options(self) -> dict[str, Any]:
        """The SDK's `start_server` keywords for TLS (none without it)."""
        if self.tls_cert is None:
            return {}
        return {"tls_cert": self.tls_cert, "tls_key": self.tls_key}

    def admit(self, payload: bytes) -> tuple[bytes, str | None]:
        """(the request without its token, why it is refused or None)."""
        try:
            value = json.loads(payload)
        except ValueError:
            return payload, "the request is not JSON"
        if not isinstance(value, dict):
            return payload, "the request is not a JSON object"
        given = value.pop("token", None)
        stripped = json.dumps(value, separators=(",", ":")).encode()
        if self.token is None:
            return stripped, "calls are off (no --foxglove-token-file)"
        if not isinstance(given, str) or not hmac.compare_digest(given.encode(), self.token.encode()):
            return stripped, "no valid token"
        return stripped, None


def read_token(path: str) -> str:
    """The token in an owner-only file (as `deploy certs` writes passwords)."""
    p = Path(path)
    try:
        info = p.stat()
    except OSError as exc:
        raise LiveAccessError(f"--foxglove-token-file {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(info.st_mode):
        raise LiveAccessError(f"--foxglove-token-file {path}: not a regular file")
    if info.st_mode & 0o077:
        raise LiveAccessError(f"--foxglove-token-file {path}: readable by others (chmod 600 it)")
    token = p.read_text(encoding="utf-8", errors="replace").strip()
    if len(token) < MIN_TOKEN or any(c.isspace() for c in token):
        raise LiveAccessError(f"--foxglove-token-file {path}: the token must be one word of {MIN_TOKEN}+ characters")
    return token


def read_tls(cert: str, key: str) -> tuple[bytes, bytes]:
    try:
        return Path(cert).read_bytes(), Path(key).read_bytes()
    except OSError as exc:
        raise LiveAccessError(f"--foxglove-tls: {exc.filename}: {exc.strerror or exc}") from None


def secure_mesh(config_file: str | None) -> bool:
    """Whether the zenoh config authenticates processes (TLS certificates or passwords)."""
    path = config_file or os.environ.get("ZENOH_CONFIG")
    if not path or not os.path.isfile(path):
        return False
    import zenoh

    try:
        conf = zenoh.Config.from_file(path)
        tls = json.loads(conf.get_json("transport/link/tls/root_ca_certificate"))
        user = json.loads(conf.get_json("transport/auth/usrpwd/user"))
    except Exception:  # an unreadable file is refused where the session opens
        return False
    return bool(tls) or bool(user)


Note = Callable[[str, bool], None]  # (line, allowed): written to the recording's log


@dataclass(frozen=True)
class CallRequest:
    """A service call as the handlers read it, its token removed."""

    payload: bytes
    client_id: int
    service_name: str
    call_id: int


def guard(access: LiveAccess, name: str, handler: Callable[[Any], bytes], note: Note) -> Callable[[Any], bytes]:
    """`handler` behind the token check: every call logged and noted with its origin."""

    def call(request: Any) -> bytes:
        payload, refused = access.admit(bytes(request.payload))
        origin = f"Foxglove client {request.client_id}"
        if refused is not None:
            line = f"live view: {name} call {request.call_id} from {origin} refused: {refused}"
            log.warning("%s", line)
            note(line, False)
            raise RuntimeError(f"refused: {refused}")
        line = f"live view: {name} call {request.call_id} from {origin} allowed (token)"
        log.info("%s", line)
        note(line, True)
        return handler(CallRequest(payload, request.client_id, request.service_name, request.call_id))

    return call
