"""The package's one exception for user-fixable problems."""


class VisionArticError(ValueError):
    """Invalid user input: files, calibration, arguments, array shapes.

    The message says what failed, what was received and how to fix it. The CLI
    prints it as one line on stderr and exits with status 2.
    """
