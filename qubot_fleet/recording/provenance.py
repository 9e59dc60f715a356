"""What a recording's metadata record says about where it came from.

Why written down in every file: a recording is read years later on another machine;
the versions of the contract, of this package and of the libraries that wrote it, the
host, the split settings and the filters say how to read it and why it holds what it holds.
"""

from __future__ import annotations

import platform
import socket
import sys
from importlib import metadata as importlib_metadata
from typing import Any

from qubot_fleet import __version__
from qubot_fleet.contract import messages as m
from qubot_fleet.recording.routes import Routes


def _version(dist: str) -> str:
    try:
        return importlib_metadata.version(dist)
    except importlib_metadata.PackageNotFoundError:
        return "unknown"


def file_metadata(
    fleet: str,
    started_ns: int,
    index: int,
    split_size: int | None,
    split_ns: int | None,
    world: Any,
    routes: Routes,
    extra: dict[str, str],
) -> dict[str, str]:
    """The metadata of file `index` of a recording (`extra`, the caller's, last)."""
    data = {
        "fleet": fleet,
        "contract_version": str(m.CONTRACT_VERSION),
        "qubot_fleet_version": __version__,
        "python_version": sys.version.split()[0],
        "zenoh_version": _version("eclipse-zenoh"),
        "foxglove_sdk_version": _version("foxglove-sdk"),
        "pydantic_version": _version("pydantic"),
        "platform": platform.platform(),
        "hostname": socket.gethostname(),
        "started_ns": str(started_ns),
        "file_index": str(index),
        "split_size": str(split_size or ""),
        "split_duration_s": str(split_ns / 1e9 if split_ns else ""),
        "world": world.name if world is not None else "",
        "topics": " ".join(p.pattern for p in routes.topics),
        "exclude": " ".join(p.pattern for p in routes.exclude),
    }
    data.update(extra)
    return data
