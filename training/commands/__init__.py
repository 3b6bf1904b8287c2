"""Subcommands of the hpsp command line; each module has ``register(subparsers)``."""

# Order shown in `hpsp --help`. Each name is a module here with a register() function.
COMMAND_MODULES = ("demo", "run", "world", "sound")
