"""The project's one error type for bad input."""


class InputError(ValueError):
    """Bad input: a malformed map, probe, pose or option.

    Raised with an "expected ..., got ..." message before any planning starts.
    It is a ``ValueError``, so ``except ValueError`` catches it too.
    """
