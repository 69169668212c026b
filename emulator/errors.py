"""Errors that end a command with one clear line on stderr and exit status 2."""


class UsageError(Exception):
    """Bad input from the user: arguments, scenario files, bus specifications.

    The CLI prints ``sbw-hil: error: <message>`` and exits with status 2, never a traceback.
    """


def one_line(text: str) -> str:
    """`text` as one printable line: newlines and tabs become spaces (runs of spaces one), other
    non-printable characters (some of which readers count as line breaks) their escapes."""
    chars = (" " if c in "\n\r\t" else c if c.isprintable() else repr(c)[1:-1] for c in str(text))
    return " ".join(part for part in "".join(chars).split(" ") if part)
