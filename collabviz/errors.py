"""What becomes a one-line message and exit status 2 instead of a traceback.

Kept apart from ``cli.py`` so every module can raise a user error without
importing the command line (imports point down only).
"""

from __future__ import annotations

EXIT_USAGE = 2


class UserError(Exception):
    """An error the user can fix; printed as lines without a traceback."""

    def __init__(self, *lines: str):
        self.lines = lines
        super().__init__("\n".join(lines))


def require_extra(module: str, extra: str, needs: str):
    """The optional ``module``, imported; or, when it is missing, a one-line error
    (``needs``, e.g. "lm build needs lemminflect") naming the extra that brings it
    (pyproject.toml's optional-dependencies): what to install, not a ModuleNotFoundError."""
    import importlib
    try:
        return importlib.import_module(module)
    except ImportError:
        raise UserError(f"{needs}: pip install 'collabviz[{extra}]'") from None


def warn(line: str) -> None:
    """A problem that does not stop the command: one line on stderr."""
    import sys
    print(f"collabviz: warning: {line}", file=sys.stderr, flush=True)


def load_action_model(path: str | None):
    """The action table named by ``--actions-table``, else the shipped one."""
    from pipeline import ActionModel
    return ActionModel.load(path) if path else ActionModel.default()
