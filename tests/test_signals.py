"""What a stop signal means in the process that receives it, checked by sending it to this one."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from objnav.procs import terminate_as_interrupt
from objnav.train.stop import stop_on_signals

pytestmark = pytest.mark.skipif(threading.current_thread() is not threading.main_thread(),
                                reason="Python takes signals in the main thread only")


@pytest.fixture
def default_sigterm():
    """SIGTERM at its default action for the test (a test runner may have its own), restored after."""
    before = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield
    signal.signal(signal.SIGTERM, before)


def test_sigterm_is_a_keyboard_interrupt_inside_and_its_default_after(default_sigterm) -> None:
    with pytest.raises(KeyboardInterrupt):
        with terminate_as_interrupt():
            os.kill(os.getpid(), signal.SIGTERM)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_an_ignored_or_handled_sigterm_is_left_as_it_is(default_sigterm) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    with terminate_as_interrupt():
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
        os.kill(os.getpid(), signal.SIGTERM)  # ignored: nothing happens
    # A training run's stop request holds through an evaluation it runs (its periodic one).
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    with stop_on_signals() as request:
        trainer_handler = signal.getsignal(signal.SIGTERM)
        with terminate_as_interrupt():
            assert signal.getsignal(signal.SIGTERM) is trainer_handler
            os.kill(os.getpid(), signal.SIGTERM)
        assert request.signal_name == "SIGTERM"  # asked to stop after the round, not interrupted
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
