"""The package's one exception for user-fixable problems."""


class VisionArticError(ValueError):
    """Invalid user input: files, calibration, arguments, array shapes.

    The message says what failed, what was received and how to fix it. The CLI
    prints it as one line on stderr and exits with status 2.
    """


def first_line(exc: BaseException, default: str | None = None) -> str:
    """The first line of ``exc``'s message, for a one-line report; ``default`` (else the
    exception's type name) when the message is empty."""
    text = str(exc)
    if text:
        return text.splitlines()[0]
    return type(exc).__name__ if default is None else default
