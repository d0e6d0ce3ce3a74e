"""Sub-commands of ``mamr-host``.

Each module in this package defines ``register(subparsers)`` which adds one (or a few) sub-commands
and sets ``func`` on its parser. ``mamr_host.cli`` discovers the modules, so a new command is a new
file here and nothing else.
"""
