"""The ``vsvision`` command: thin subcommands over library functions (``commands``) and their
parser (``parser``). Exit codes: 0 done, 2 bad input, 3 safe stop or diverged loop,
130 interrupted, 143 terminated, 1 an internal error."""

from .commands import main, parse_sets
from .parser import build_parser

__all__ = ["build_parser", "main", "parse_sets"]
