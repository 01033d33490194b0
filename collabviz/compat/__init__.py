"""Every use of a library's private API, one module per library (``viser``, ...).

Each module checks the library's version it was written against and fails
loudly, not silently, when what it relies on is gone; a canary test per module
(tests/test_compat.py) breaks on an upgrade before a user does.
"""


class CompatError(RuntimeError):
    """A library is not the version, or no longer has the internals, a compat module was written for."""
