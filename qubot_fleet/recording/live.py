"""The live view's server: the Foxglove SDK's WebSocket server on a recorder's channels.

Why here, below the nodes: the standalone recorder (`record --foxglove`) and the
mainframe serve the same way; the mainframe adds its task services and takes clicked
goals (nodes/mainframe/live.py), so it alone passes a `listener` and asks clients to publish.
"""

from __future__ import annotations

from typing import Any

import foxglove
from foxglove.websocket import Capability


def start_live_server(
    context: Any,
    name: str,
    host: str,
    port: int,
    services: list[Any] | None = None,
    tls: dict[str, Any] | None = None,
    listener: Any = None,
) -> Any:
    """The server, started; `.port` is the port it listens on (0 asks for a free one).
    `tls` holds `tls_cert` and `tls_key` (PEM) for wss (nodes/live_access.py); a
    `listener` takes what clients publish (clicks), advertised only when there is one."""
    capabilities = [Capability.Services] if services else []
    if listener is not None:
        capabilities.append(Capability.ClientPublish)
    return foxglove.start_server(
        name=name,
        host=host,
        port=port,
        context=context,
        services=services or None,
        capabilities=capabilities,
        server_listener=listener,
        supported_encodings=["json"],
        **(tls or {}),
    )
