"""Graceful stops: which signals stop a run at the next episode end, and who acts after that.

SIGTERM and SIGINT (Slurm's time limit, Ctrl-C, ``docker stop``) and the preemption signal of a
submitit job (``SUBMITIT_PREEMPT_SIGNAL``, USR2 by default; ``--signal=USR2@300`` in conf/hydra/
launcher/slurm.yaml) all ask for the same thing: a checkpoint at the next episode end, then the run is
KILLED, which ``resume=auto`` continues. The same signal a second time stops at once (Ctrl-C twice).
A preemption notice may be two signals, SIGTERM and USR2 in either order (Slurm with
``preempt_send_user_signal``; submitit's own preemption test sends both): together they are one stop.

The preemption signal was submitit's before it was ours: its handler requeues the job and exits. We
hand the signal back to that handler only after the checkpoint is written and the MLflow run is
marked KILLED (``hand_over``), so the requeued job resumes the same run instead of starting anew.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Callable
from typing import Any

import lightning as L

log = logging.getLogger("shiftnorm")


def preemption_signal() -> signal.Signals:
    """The signal submitit's handler takes as preemption (its own rule: SUBMITIT_PREEMPT_SIGNAL)."""
    name = os.environ.get("SUBMITIT_PREEMPT_SIGNAL", "USR2")
    return signal.Signals[name if name.startswith("SIG") else f"SIG{name}"]


class StopOnSignal:
    """Within ``with``: the stop signals set ``stop`` (checkpoint at the next episode end, then stop)."""

    def __init__(self, stop: threading.Event) -> None:
        self.stop = stop
        self.signum: int | None = None
        self.received: set[int] = set()
        self.preempt = preemption_signal()
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            for sig in dict.fromkeys((signal.SIGTERM, signal.SIGINT, self.preempt)):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    @property
    def handled(self) -> list[str]:
        """The names of the signals handled here (none outside ``with``, or off the main thread)."""
        return [signal.Signals(sig).name for sig in self._previous]

    def _handle(self, signum: int, frame: Any) -> None:
        if signum in self.received:
            raise KeyboardInterrupt  # the same signal again: stop now
        self.received.add(signum)
        if self.signum is not None and signum != self.preempt:
            return  # e.g. SIGTERM after the preemption signal: the stop under way is already the right one
        self.signum = signum  # the preemption signal, first or after SIGTERM: the stop ends in a requeue
        self.stop.set()
        log.warning(
            "received %s: checkpointing at the next episode end, then stopping", signal.Signals(signum).name
        )

    def __exit__(self, *exc: Any) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)

    def reclaim(self) -> None:
        """Take SIGTERM back from Lightning, which would stop at the next batch, not an episode end."""
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self._handle)

    def hand_over(self) -> None:
        """After a preemption stop is recorded: run the handler the signal had before (submitit's
        requeue-and-exit), if it had one. Nothing to do after any other stop."""
        previous: Callable | None = self._previous.get(self.preempt)
        if self.signum == self.preempt and callable(previous):
            log.info("handing %s to the handler it had before (the job's requeue)", self.preempt.name)
            previous(self.signum, None)


class ReclaimSignals(L.Callback):
    def __init__(self, signals: StopOnSignal) -> None:
        self.signals = signals

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self.signals.reclaim()
        if self.signals.handled:  # (main thread only) from here on, a stop signal is ours
            # also the readiness line that the resume tests wait for before they send a signal
            log.info("%s: a checkpoint at the next episode end, then stop", ", ".join(self.signals.handled))
