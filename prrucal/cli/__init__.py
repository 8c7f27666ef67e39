"""The command line (README: Commands): a thin layer that parses options, reads and writes
files and prints; the work is in the library's stage packages.

- ``app``: the Typer app, assembling the commands; ``main()``, the console entry point
- ``common``: the error console, shared options, the one-line error wrapper, progress
- ``plan_commands``: check, ik, fk, plan
- ``measurement_commands``: import
- ``fit_commands``: identify
- ``deliver_commands``: validate, compensate, report
- ``virtual_commands``: simulate, study, demo
"""

from .app import app, main

__all__ = ["app", "main"]
