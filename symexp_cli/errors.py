"""Error types shared by the library and the CLI.

The library raises these; the CLI turns them into one-line messages and exit codes
(``InputError`` -> exit 2, ``SymexpFailure`` -> exit 1), so no traceback ever reaches a user for a bad file.
"""



class InputError(ValueError):
    """Bad input: a file that cannot be read, a missing or invalid key, a value out of range.

    The message names the file (and the key where there is one) and the problem, in one line.
    """

    def __init__(self, message: str, path=None, key=None):
        self.path = None if path is None else str(path)
        self.key = key
        prefix = ""
        if self.path:
            prefix = f"{self.path}: "
        if key:
            prefix += f"{key}: "
        super().__init__(prefix + message)


class SymexpFailure(RuntimeError):
    """The input was fine but the job has no solution (no winning controller, start outside the domain)."""
