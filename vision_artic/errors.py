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


def suggest(word: str, choices: list[str]) -> str | None:
    """The choice closest to ``word`` for a "did you mean" (case-insensitive, difflib's
    ratio of at least 0.6), None when none is close."""
    import difflib

    upper = {c.upper(): c for c in choices}
    close = difflib.get_close_matches(word.upper(), list(upper), n=1, cutoff=0.6)
    return upper[close[0]] if close else None
