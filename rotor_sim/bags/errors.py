"""The one error of the bag modules: :class:`BagError`, whose text is one line."""
from __future__ import annotations


class BagError(Exception):
    """A user-facing problem with a bag; ``str(e)`` is one line."""

    def __init__(self, message: object) -> None:
        super().__init__(" ".join(str(message).split()))


def one_line(e: BaseException) -> str:
    """``Type: text`` of an exception on one line (to wrap a library error in a BagError)."""
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__
