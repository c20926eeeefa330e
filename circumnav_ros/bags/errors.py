"""The errors of the bag tools, each said in one line."""
from __future__ import annotations


class BagError(ValueError):
    """A bag that is missing, unreadable, inconsistent or without the data asked for."""


class OutputError(ValueError):
    """An output that cannot be written safely: it exists, is a link, or is an input."""


MESSAGE_CHARS = 500  # an error message is cut to its first line and to this many characters


def one_line(exc: BaseException, limit: int = MESSAGE_CHARS) -> str:
    """Return the first line of ``exc``'s message (its type when empty), cut to ``limit``."""
    lines = str(exc).strip().splitlines()
    text = lines[0].strip() if lines and lines[0].strip() else type(exc).__name__
    if len(lines) > 1 or len(text) > limit:
        text = text[:limit - 4].rstrip() + ' ...'
    return text
