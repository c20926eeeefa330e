"""The one error of the bag tools: a bag that cannot be used, said in one line."""
from __future__ import annotations


class BagError(ValueError):
    """A bag that is missing, unreadable, inconsistent or without the data asked for."""
