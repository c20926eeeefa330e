"""The errors of the bag tools, each said in one line."""
from __future__ import annotations


class BagError(ValueError):
    """A bag that is missing, unreadable, inconsistent or without the data asked for."""


class OutputError(ValueError):
    """An output that cannot be written safely: it exists, is a link, or is an input."""
