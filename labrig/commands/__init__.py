"""Subcommands of the `labrig` CLI: each module exposes `register(subparsers)`."""
