"""The one exception that means "bad input" (exit code 2 on the command line), and how its messages show a number.

:class:`InputError` is a ``ValueError``, so code that catches ``ValueError`` keeps working; the command line
reports it as a usage error (exit 2, one line), and every other exception as a failed run (exit 1, the
traceback with ``SIRL_DEBUG=1``): a ``ValueError`` raised deep inside a run is a bug, not bad input.
"""

from __future__ import annotations


class InputError(ValueError):
    """A value given by the user (an argument, a config key, a run directory) that is not allowed."""


def number_text(x: float) -> str:
    """A number as a message shows it: an integer without a fraction (``100``, not ``100.0``), else ``%g``."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"
