"""The one error a user's input raises: a scene file, an override, a sweep or a live value that
cannot be used. Every layer raises it; the CLI prints its one line without a traceback."""

from __future__ import annotations


class ConfigError(ValueError):
    """A scene file or override that cannot be used; the message says why and what would do.

    The message is one line whatever the input held: control characters that came in with a
    key or a value (a newline in a ``--set``) are shown escaped."""

    def __init__(self, message: str = ""):
        message = str(message)
        if any(ord(ch) < 32 or ord(ch) == 127 for ch in message):
            message = "".join(ch if 32 <= ord(ch) != 127 else repr(ch)[1:-1] for ch in message)
        super().__init__(message)
