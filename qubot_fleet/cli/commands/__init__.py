"""One module per subcommand; see `qubot_fleet.cli` for the protocol a module follows."""
