"""A multi-host fleet's files: the manifest, zenoh security configs, certificates, systemd units.

Files only: nothing here starts a process or opens a session (`ops/` supervises; the
`deploy` commands and `launch --manifest` read and write these).
"""
