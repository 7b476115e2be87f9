"""The command line's error line: ``hemosph: error: MESSAGE`` on stderr and exit status 2, shared by the CLI's
commands (hemosph.app.cli, hemosph.app.sweep)."""

from __future__ import annotations

import sys


def fail(msg: str) -> int:
    """Print ``hemosph: error: msg`` to stderr; return 2 (the usage-error exit status)."""
    print(f"hemosph: error: {msg}", file=sys.stderr)
    return 2
