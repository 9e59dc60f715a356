#!/usr/bin/env python3
"""Make a fleet CA and one TLS certificate, key and zenoh password per process.

    deploy/security/make-certs.py --out certs --qubots q01 q02 q03
    deploy/security/make-certs.py --manifest deploy/fleet.example.toml
    deploy/security/make-certs.py --out certs --routers router-alpha router-beta \\
        --san router-alpha=alpha.example.org,192.0.2.10 --qubots q01

Writes into the folder: ca.pem, ca.key (keep it off the fleet hosts), NAME.pem + NAME.key
for `router` (or each --routers name), `mainframe`, `cli`, `qnet`, `recorder` and
`qubot-<id>`; users.txt (the routers' zenoh user:password dictionary) and passwords.json
(read when configs are rendered). An existing CA in the folder is reused, so qubots can
be added later without re-issuing the others. Needs the `cryptography` package.
Same as `qubot-fleet deploy certs ...`; then render configs with `qubot-fleet deploy configs`.
"""

import sys
from pathlib import Path

try:
    from qubot_fleet.cli import main
except ImportError:  # run from a checkout without installing the package
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from qubot_fleet.cli import main

if __name__ == "__main__":
    sys.exit(main(["deploy", "certs", *sys.argv[1:]]))
