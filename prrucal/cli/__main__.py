"""``python -m prrucal.cli``: the prrucal command."""

from .app import main

main()
