"""The panel's "fit" button: ``collabviz fit`` on the panel's clips with truth, in a child process.

The fit runs as the command does (Optuna, cross-validation, ``FIT_DIR``), in
its own process so the panel stays responsive and the fit gets a core of its
own; it dies with the panel (``PR_SET_PDEATHSIG``). Its progress lines reach
the panel's status line; when it ends, its parameters become a new entry of
the preset dropdown, so a user sees, clip by clip, what the fit changed.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from pipeline import Params

#: trials per search and folds of the panel's fit (the command's defaults are for a night's run)
TRIALS, FOLDS = 60, 3


@dataclass(frozen=True)
class Fitted:
    folder: Path
    params: Params
    summary: str     # one line: in sample, held out


class FitRunner:
    """One fit at a time; ``on_progress(line)`` while it runs, then ``on_done(Fitted)`` or ``on_error(line)``."""

    def __init__(self, on_progress: Callable[[str], None], on_done: Callable[[Fitted], None],
                 on_error: Callable[[str], None], trials: int = TRIALS, folds: int = FOLDS):
        self.on_progress, self.on_done, self.on_error = on_progress, on_done, on_error
        self.trials, self.folds = trials, folds
        self.proc: subprocess.Popen | None = None
        self._lock = threading.Lock()

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def start(self, clips: list[Path], out: Path) -> None:
        from .viewer import die_with_parent
        with self._lock:
            if self.running:
                raise RuntimeError("a fit is already running")
            folds = min(self.folds, len(clips))
            if folds < 2:
                raise RuntimeError("fitting needs at least two clips with a truth.json")
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "collabviz", "fit", *map(str, clips), "--objective", "sentences",
                 "--trials", str(self.trials), "--folds", str(folds), "--out", str(out)],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                preexec_fn=die_with_parent())
        threading.Thread(target=self._follow, args=(self.proc, out), name="collabviz-fit", daemon=True).start()

    def _follow(self, proc: subprocess.Popen, out: Path) -> None:
        last = ""
        begun = time.monotonic()
        for line in proc.stderr:
            last = line.strip() or last
            if last.startswith("fit: "):
                self.on_progress(f"{last[5:]} ({time.monotonic() - begun:.0f} s in all)")
        if proc.wait() != 0:
            self.on_error(last.removeprefix("collabviz: ") or f"fit exited with status {proc.returncode}")
            return
        try:
            report = json.loads((out / "fit.json").read_text())
            summary = (f"{report['in_sample']['correct']}/{report['in_sample']['clips']} clips correct in sample "
                       f"({report['preset']}: {report['baseline']['in_sample']['correct']}); held out "
                       f"{report['cv']['mean']:.2f} ± {report['cv']['std']:.2f}")
            params = Params.from_dict(report["params"], source=str(out / "fit.json"))
        except (OSError, ValueError, KeyError, TypeError) as exc:   # the status line must not hang on "fit: …"
            self.on_error(f"{out / 'fit.json'}: not a fit's report ({exc})")
            return
        self.on_done(Fitted(out, params, summary))

    def stop(self) -> None:
        with self._lock:
            if self.running:
                self.proc.terminate()
                try:
                    self.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
