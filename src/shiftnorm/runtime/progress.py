"""What a run prints: one progress bar over env frames of the budget, and one summary line.

The bar moves from the first frame on: the stream reports every env step (in the seed phase too)
and every evaluation episode, so the phase it is in (``seed``, ``train``, ``eval 2/10``) is always on
screen, with env frames/s (end to end) and the last training and evaluation returns. It is the
run's only bar: a Lightning ``ProgressBar`` callback, so Lightning adds none of its own.
"""

from __future__ import annotations

import logging
import os
import sys
import time
import warnings
from typing import IO, TYPE_CHECKING, Any

import lightning as L
from lightning.pytorch.callbacks.progress import ProgressBar
from tqdm import tqdm

if TYPE_CHECKING:
    from shiftnorm.data.stream import OnlineStream

# Lightning and MLflow lines that are not the user's business in a default run: the accelerator
# report (our start line says which device and precision), the litlogger tip, "max_epochs=1
# reached" after a stop, the weights_only default, MLflow's "creating tables" on a new store.
QUIET_LOGGERS = ("lightning.pytorch", "lightning.fabric", "mlflow")
QUIET_WARNINGS = (r".*LeafSpec.*",)  # a deprecation inside Lightning's own pytree helper


def quiet_library_output() -> None:
    """Silence library chatter below WARNING (their warnings and errors still print)."""
    # MLflow sets its loggers' level when it is first imported (Lightning imports it lazily): say
    # which level it is to set, unless the user did
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "WARNING")
    for name in QUIET_LOGGERS:
        logging.getLogger(name).setLevel(logging.WARNING)
    for message in QUIET_WARNINGS:
        warnings.filterwarnings("ignore", message=message)


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


class FrameProgressBar(ProgressBar):
    """One tqdm bar: env frames of ``num_train_frames``, fed by the stream's progress reports."""

    def __init__(self, num_train_frames: int, stream: OnlineStream, file: IO[str] | None = None) -> None:
        super().__init__()
        self.num_train_frames = num_train_frames
        self.stream = stream
        self.file = file if file is not None else sys.stderr
        self.bar: tqdm | None = None
        self._enabled = True
        self._name = ""
        self._shown_phase = ""
        self._texts_at = 0.0  # when the description and postfix were last set

    def disable(self) -> None:
        self._enabled = False

    def enable(self) -> None:
        self._enabled = True

    def on_train_start(self, trainer: L.Trainer | None, pl_module: L.LightningModule | None) -> None:
        if not self._enabled:
            return
        self._name = pl_module.__class__.__name__ if pl_module is not None else "run"
        interactive = hasattr(self.file, "isatty") and self.file.isatty()
        self.bar = tqdm(
            total=self.num_train_frames,
            initial=self.stream.frames,  # a resumed run continues its count
            unit="frame",
            desc=f"{self._name} [{self._phase(self.stream.frames)}]",
            file=self.file,
            mininterval=0.5 if interactive else 30.0,  # a log file gets a line every 30 s, not a flood
            dynamic_ncols=interactive,
            smoothing=0.05,
        )
        self._shown_phase = self._phase(self.stream.frames)
        self.stream.progress = self.show

    def _phase(self, frames: int) -> str:
        return "seed" if frames <= self.stream.num_seed_frames else "train"  # as the stream reports it

    def show(self, phase: str, frames: int) -> None:
        """The stream's report: ``phase`` after an env step or before an evaluation episode."""
        bar = self.bar
        if bar is None:
            return
        changed = phase != self._shown_phase
        if not changed and time.monotonic() - self._texts_at < bar.mininterval:
            bar.update(frames - bar.n)  # called every env step: only count until a redraw is due
            return
        self._shown_phase, self._texts_at = phase, time.monotonic()
        desc = f"{self._name} [{phase}]"
        postfix = (
            f"train R {_fmt(self.stream.last_train_return)}, eval R {_fmt(self.stream.last_eval_return)}"
        )
        bar.set_description_str(desc, refresh=False)
        bar.set_postfix_str(postfix, refresh=False)
        bar.update(frames - bar.n)  # redraws at most every mininterval
        if changed:
            bar.refresh()  # a new phase shows at once

    def _close(self) -> None:
        if self.bar is not None:
            self.show("end", self.stream.frames)  # the last returns, not those of the last redraw
            self.bar.close()
            self.bar = None
        self.stream.progress = None

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._close()

    def on_exception(
        self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException
    ) -> None:
        self._close()

    def state_dict(self) -> dict[str, Any]:
        return {}


def summary_line(
    status: str, frames: int, budget: int, wall_s: float, new_frames: int, stream: OnlineStream
) -> str:
    """How a run ended, in one line: status, frames of the budget, wall time, rate, last returns."""
    minutes, seconds = divmod(int(round(wall_s)), 60)
    rate = new_frames / wall_s if wall_s > 0 else 0.0
    last_eval, last_train = _fmt(stream.last_eval_return), _fmt(stream.last_train_return)
    returns = f"last eval return {last_eval}, last train return {last_train}"
    elapsed = f"{minutes}m{seconds:02d}s"
    return f"{status} at {frames}/{budget} frames after {elapsed} ({rate:.1f} frames/s); {returns}"
