"""`--ros2` and `--ros2-domain`, the one spelling `qubot`, `mainframe`, `launch` and `demo` share."""

from __future__ import annotations

import argparse
import os

from qubot_fleet.ros2.graph import DISTROS, Ros2Options

DOMAIN_ENV = "ROS_DOMAIN_ID"
MAX_DOMAIN = 232  # ROS 2's highest domain id


def add_ros2_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--ros2",
        action="store_true",
        help=f"also publish {what} to ROS 2 over rmw_zenoh (docs/ros2.md; needs the ros2 extra)",
    )
    parser.add_argument(
        "--ros2-domain",
        type=int,
        default=None,
        metavar="N",
        help=f"the ROS 2 domain of --ros2 (default: ${DOMAIN_ENV}, else 0)",
    )
    parser.add_argument(
        "--ros2-distro",
        choices=DISTROS,
        default="jazzy",
        help="the ROS 2 release whose rmw_zenoh reads --ros2 (its keys' type hashes; default: jazzy)",
    )


def ros2_options(args: argparse.Namespace, env: dict[str, str] | None = None) -> Ros2Options | None:
    """The domain and distribution to publish for, None when --ros2 is off; ValueError for a bad one."""
    if not getattr(args, "ros2", False):
        return None
    value = args.ros2_domain
    if value is None:
        text = (os.environ if env is None else env).get(DOMAIN_ENV, "").strip() or "0"
        try:
            value = int(text)
        except ValueError:
            raise ValueError(f"${DOMAIN_ENV} must be a number, got {text!r}") from None
    if not 0 <= value <= MAX_DOMAIN:
        raise ValueError(f"the ROS 2 domain must be in 0..{MAX_DOMAIN}, got {value}")
    return Ros2Options(int(value), getattr(args, "ros2_distro", "jazzy"))


def ros2_arguments(options: Ros2Options | None) -> list[str]:
    """The flags that ask a child process (`launch`'s qubots and mainframe) for the same."""
    if options is None:
        return []
    return ["--ros2", "--ros2-domain", str(options.domain), "--ros2-distro", options.distro]
