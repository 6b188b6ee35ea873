"""StopOnSignal: which signal sequences stop at the next episode end and which stop at once.

A preemption notice can be two signals: Slurm sends SIGTERM to a preempted job and, with
``SlurmctldParameters=preempt_send_user_signal``, the job's ``--signal`` (USR2, submitit's preemption
signal), in either order; submitit's own preemption test (``SlurmJob._interrupt``) sends SIGTERM then
USR2. Such a pair must still checkpoint at the episode end and hand USR2 to submitit's requeue.
Only a repeat of a signal already received (Ctrl-C twice) stops at once.
"""

from __future__ import annotations

import os
import signal
import threading

import pytest

from shiftnorm.runtime.stop_signals import StopOnSignal


@pytest.fixture
def requeues():
    """The handler USR2 had before (submitit's requeue-and-exit, here a recorder), restored afterwards."""
    calls: list[int] = []
    previous = signal.signal(signal.SIGUSR2, lambda signum, frame: calls.append(signum))
    yield calls
    signal.signal(signal.SIGUSR2, previous)


def deliver(*signals: signal.Signals) -> None:
    for sig in signals:
        os.kill(os.getpid(), sig)  # handled before os.kill returns (main thread)


@pytest.mark.parametrize("order", [(signal.SIGTERM, signal.SIGUSR2), (signal.SIGUSR2, signal.SIGTERM)])
def test_a_preemption_notice_of_two_signals_stops_at_the_episode_end_and_requeues(order, requeues):
    stop = threading.Event()
    with StopOnSignal(stop) as signals:
        deliver(*order)  # before the fix: the second raised KeyboardInterrupt (no checkpoint, no requeue)
        assert stop.is_set()
        signals.hand_over()
    assert requeues == [signal.SIGUSR2]


def test_sigterm_alone_stops_without_a_requeue(requeues):
    stop = threading.Event()
    with StopOnSignal(stop) as signals:
        deliver(signal.SIGTERM)
        signals.hand_over()
    assert stop.is_set() and requeues == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGUSR2])
def test_the_same_signal_twice_stops_at_once(sig, requeues):
    stop = threading.Event()
    with StopOnSignal(stop), pytest.raises(KeyboardInterrupt):
        deliver(sig, sig)
    assert requeues == []


def test_the_previous_handlers_are_back_after_the_block(requeues):
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT, signal.SIGUSR2)}
    with StopOnSignal(threading.Event()) as signals:
        assert set(signals.handled) == {"SIGTERM", "SIGINT", "SIGUSR2"}
    assert {s: signal.getsignal(s) for s in before} == before
