"""``python -m collidability``: the same command line as ``collidability``."""

from .cli import main

main()
