"""What becomes a one-line message and exit status 2 instead of a traceback.

Kept apart from ``cli.py`` so every module can raise a user error without
importing the command line (imports point down only).
"""

from __future__ import annotations

EXIT_USAGE = 2
EXIT_INTERNAL = 1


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


def is_user_error(exc: BaseException) -> bool:
    """A bad file or value the user can fix (exit 2), not a defect of this tool."""
    from pipeline import ActionTableError, DetectionsError, ParamsError, ParseError
    from pipeline.cachedirs import CachePlaceError
    from pipeline.inputfile import InputFileError
    from pipeline.language import CorpusError
    from pipeline.perception.detect import InputError, SettingsError
    from pipeline.perception.models import ModelError
    from .truth import TruthError
    return isinstance(exc, (UserError, DetectionsError, ParamsError, ParseError, ActionTableError, OSError,
                            InputError, ModelError, SettingsError, TruthError, InputFileError, CorpusError,
                            MemoryError, CachePlaceError))


def classify(exc: BaseException) -> tuple[list[str], int]:
    """What an exception says to the user and the exit status it gives, decided
    here once for every command (``collabviz run`` and each input of ``batch``
    alike): a user error's own lines (every problem of a detections file) and 2,
    else one ``internal error`` line and 1."""
    from pipeline import DetectionsError
    if isinstance(exc, DetectionsError) and exc.problems:
        return list(exc.problems), EXIT_USAGE
    if isinstance(exc, UserError):
        return list(exc.lines), EXIT_USAGE
    from pipeline.perception.detect import SettingsError
    if isinstance(exc, SettingsError):  # the pipeline names its settings; here they are the flags
        from pipeline.params import flag_name
        return [exc.worded(flag_name)], EXIT_USAGE
    if isinstance(exc, MemoryError):
        return [f"out of memory{': ' + str(exc) if str(exc) else ''} (the input needs more memory than "
                "this process may use)"], EXIT_USAGE
    if isinstance(exc, OSError) and exc.filename:
        return [f"{exc.filename}: {exc.strerror or exc}"], EXIT_USAGE
    lines = [ln for ln in str(exc).strip().splitlines() if ln.strip()] or [type(exc).__name__]
    if is_user_error(exc):
        return lines, EXIT_USAGE
    return [f"internal error: {type(exc).__name__}: {lines[0]}"], EXIT_INTERNAL
