"""The one project error type.

Library code raises :class:`St3mError` with a message that says what went wrong
and how to fix it; the CLI catches it once at the top and turns it into exit
code 2 and that message (no traceback).
"""

from __future__ import annotations

__all__ = ["St3mError", "St3mWarning"]


class St3mError(Exception):
    """A user-facing error: bad input, missing file, unsupported model, ..."""


class St3mWarning(UserWarning):
    """Valid but unwise input (a policy flown on a vehicle it was not trained for, ...): library code
    ``warnings.warn``s it; the CLI prints it as one ``warning:`` line on stderr."""
