"""Evaluation off the training loop's critical path (``perf.concurrent_eval``).

An evaluation starts at its frame as before, but runs on a thread of its own while training goes on.
It acts with a snapshot of the acting weights taken at that frame (``snapshot()``: a second agent
loaded with the live agent's ``state_dict``), on the stream's eval env, which only this thread uses
while it runs. Training draws nothing from the eval env and the snapshot draws no random numbers
in eval mode, so the returns are those a sequential evaluation at that frame would give (tested),
and training itself is unchanged. One evaluation runs at a time: the next one first waits.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any

from shiftnorm.data.batch import EvalRecord
from shiftnorm.data.eval_episodes import Policy

# snapshot() -> (a policy acting with a copy of the current weights, that copy's state_dict on the CPU)
Snapshot = Callable[[], tuple[Policy, dict[str, Any]]]


class EvalWorker:
    """One long-lived thread runs every evaluation: MuJoCo's EGL context stays current on the thread
    that first rendered with it, so the eval env must always render on the same one."""

    def __init__(self, snapshot: Snapshot) -> None:
        self._snapshot = snapshot
        self._jobs: queue.Queue[Callable[[], None] | None] = queue.Queue()
        self._done = threading.Event()
        self._busy = False
        self._result: EvalRecord | None = None
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None

    @property
    def busy(self) -> bool:
        return self._busy

    def _serve(self) -> None:
        while (job := self._jobs.get()) is not None:
            job()
            self._done.set()

    def start(self, job: Callable[[Policy], EvalRecord]) -> EvalRecord | None:
        """Wait for the evaluation in flight (returned), snapshot the weights, run ``job`` on the thread."""
        finished = self.wait()
        policy, weights = self._snapshot()

        def run() -> None:
            try:
                record = job(policy)
                record.weights = weights
                self._result = record
            except BaseException as exc:  # re-raised on the training thread by wait()/poll()
                self._error = exc

        if self._thread is None:
            self._thread = threading.Thread(target=self._serve, name="shiftnorm-eval", daemon=True)
            self._thread.start()
        self._done.clear()
        self._busy = True
        self._jobs.put(run)
        return finished

    def close(self, on_thread: Callable[[], None]) -> None:
        """Wait for the evaluation in flight, run ``on_thread`` on the worker's thread (free the eval
        env's rendering context where it is current), and end the thread."""
        try:
            self.wait()
        finally:
            if self._thread is not None:
                self._jobs.put(on_thread)
                self._jobs.put(None)
                self._thread.join()
                self._thread = None

    def poll(self) -> EvalRecord | None:
        """The finished evaluation's record, if it has finished (then the worker is free)."""
        return self.wait() if self._busy and self._done.is_set() else None

    def wait(self) -> EvalRecord | None:
        """Block until the evaluation in flight ends; its record (None if none was running)."""
        if not self._busy:
            return None
        self._done.wait()
        self._busy = False
        record, error, self._result, self._error = self._result, self._error, None, None
        if error is not None:
            raise error
        return record
