"""The one exception raised when a message, or a value meant for one, is malformed."""
from __future__ import annotations


class MessageValidationError(ValueError):
    """A message (or a value to put in one) is malformed; the text says what to fix."""
