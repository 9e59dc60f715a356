"""Writing a Foxglove layout file for the commands that make one (launch, demo, replay
serve, deploy foxglove-layout): never over a file a user made, unless --force."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from qubot_fleet.cli import CliError


def write_layout(path: str | Path, layout: dict[str, Any], force: bool = False) -> Path:
    from qubot_fleet.recording.layout import dumps

    target = Path(path)
    if target.exists() and not force:
        raise CliError(f"{target} exists: pass --force to replace it")
    if not target.parent.is_dir():
        raise CliError(f"{target.parent} is not a folder")
    try:
        target.write_text(dumps(layout), encoding="utf-8")
    except OSError as exc:
        raise CliError(f"cannot write {target}: {exc.strerror or exc}") from None
    return target


def layout_of_recording(recording: str) -> dict[str, Any]:
    from qubot_fleet.recording.layout import recording_layout
    from qubot_fleet.recording.reader import Recording

    with Recording(recording) as rec:
        return recording_layout(rec)


LAUNCH_LAYOUT = "foxglove-layout.json"


def write_fleet_layout(plan: Any, specs: list[Any], run_dir: Path) -> str | None:
    """`<run_dir>/foxglove-layout.json` for a launch's fleet (its name, its qubots), when it
    has a live view; the line that tells the user where it is (None: no live view)."""
    from qubot_fleet.ops.local_fleet import qubot_names
    from qubot_fleet.recording.layout import fleet_layout
    from qubot_fleet.world.grid import load_world

    if not plan.foxglove:
        return None
    path = run_dir / LAUNCH_LAYOUT
    if path.exists():
        return f"{path} exists and was kept (it may be another fleet's)"
    try:
        world = load_world(plan.world)
    except (OSError, ValueError):
        world = None
    run_dir.mkdir(parents=True, exist_ok=True)
    # launch and demo serve a read-only view (no token): a layout without calls or clicks
    write_layout(path, fleet_layout(plan.fleet, qubot_names(specs), world, goals=False))
    return f"{path} (Foxglove: Layouts, Import from file)"
