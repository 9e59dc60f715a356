"""One MCAP file written by the Foxglove SDK's Rust writer, and the names a recording may take.

Why the SDK: its writer takes a message's bytes and a log time and does the rest
(chunking, zstd, indexes, statistics) in Rust, several times faster than the pure-Python
`mcap` Writer. What it does not take, and what replaces it:

* publish time: the SDK writes the log time as the publish time; a message's own time is
  inside it (`stamp_ns`, `updated_ns`), which is where every reader of ours looks;
* the header's `library` field says the SDK; our versions are in the metadata record;
* sequence: the SDK numbers each channel's messages itself (1, 2, ...); a message's own
  `seq` is inside it;
* metadata, attachments, flush: `write_metadata`, `attach`, `flush` (the recorder flushes
  every 0.5 s, so a reader of an unfinished file sees all but the last 0.5 s);
* splitting: a new writer per file on the same context (channels are written again into
  each file on first use, so every file stands alone).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import foxglove
from foxglove.mcap import MCAPWriteOptions


class RecordingError(OSError):
    """A recording that cannot start; its text is one line for the user."""


def split_path(base: Path, index: int) -> Path:
    """`fleet.mcap` -> `fleet_000.mcap`, `fleet_001.mcap`, ... (used when splitting)."""
    return base.with_name(f"{base.stem}_{index:03d}{base.suffix or '.mcap'}")


def _taken(base: Path) -> bool:
    return base.exists() or split_path(base, 0).exists()


def free_path(base: Path, overwrite: bool = False) -> Path:
    """`base` when it is free (or `overwrite`), else the first free `fleet.1.mcap`, `fleet.2.mcap`, ...
    A recording is never overwritten unless asked: a restart on the same path keeps the
    crashed run's file for `replay recover`."""
    if base.is_dir():
        raise RecordingError(f"cannot record to {base}: it is a folder, not a file")
    if base.exists() and not base.is_file():
        # A device or a pipe: numbering beside it (`/dev/full.1.mcap`) would write where no
        # one asked, and the writer seeks, splits and measures a file, so none is used.
        raise RecordingError(f"cannot record to {base}: not a regular file (a device or a pipe); give a file's path")
    if overwrite or not _taken(base):
        return base
    suffix = base.suffix or ".mcap"
    n = 1
    while _taken(base.with_name(f"{base.stem}.{n}{suffix}")):
        n += 1
    return base.with_name(f"{base.stem}.{n}{suffix}")


def runs_of(path: Path) -> list[Path]:
    """Every recording made on the path of `path` (`fleet.mcap`, `fleet.1.mcap`, ...), oldest
    first: the last one is the current (or latest) recording."""
    stem = path.stem
    base = stem.rsplit(".", 1)[0] if stem.rsplit(".", 1)[-1].isdigit() and "." in stem else stem
    first = path.with_name(base + (path.suffix or ".mcap"))
    found = [first] if first.exists() else []
    n = 1
    while path.with_name(f"{base}.{n}{path.suffix or '.mcap'}").exists():
        found.append(path.with_name(f"{base}.{n}{path.suffix or '.mcap'}"))
        n += 1
    return found


class SdkFile:
    """An MCAP file being written from every channel of `context`."""

    def __init__(self, path: Path, context: foxglove.Context, chunk_size: int, overwrite: bool) -> None:
        self.path = path
        self.messages = 0
        self.first_log_ns: int | None = None
        self.finished = False
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            options = MCAPWriteOptions(profile="", chunk_size=chunk_size, compression_threads=0)
            self._writer = foxglove.open_mcap(
                str(path), allow_overwrite=overwrite, context=context, writer_options=options
            )
        except OSError as exc:
            raise RecordingError(f"cannot record to {path}: {exc.strerror or exc}") from None
        except RuntimeError as exc:  # the SDK's FoxgloveError: its header could not be written
            raise RecordingError(f"cannot record to {path}: {exc}") from None

    def size(self) -> int:
        try:
            return os.path.getsize(self.path)
        except OSError:
            return 0

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        with _as_oserror():
            self._writer.write_metadata(name, data)

    def add_attachment(self, name: str, media_type: str, data: bytes, log_ns: int) -> None:
        with _as_oserror():
            self._writer.attach(log_time=log_ns, create_time=log_ns, name=name, media_type=media_type, data=data)

    def flush(self) -> None:
        """Close the open chunk and hand it to the OS: a crash after this loses none of it."""
        with _as_oserror():
            self._writer.flush()

    def finish(self) -> None:
        if self.finished:
            return
        self.finished = True
        with _as_oserror():
            self._writer.close()


@contextmanager
def _as_oserror() -> Iterator[None]:
    """The SDK reports a failed write (full disk, a file size limit) as a RuntimeError; the
    recorder treats every failed write alike, as the OSError it is underneath."""
    try:
        yield
    except RuntimeError as exc:
        raise OSError(f"write failed: {exc}") from None
