"""What a stop signal means in the process that receives it, checked by sending it to this one."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from objnav.procs import signal_handlers_kept, terminate_as_interrupt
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


def test_a_librarys_handlers_are_replaced_by_the_callers_again(default_sigterm) -> None:
    """``ray.init`` installs SIGTERM and SIGINT handlers of its own; inside
    :func:`signal_handlers_kept` a library may, and after it the caller's are back in place
    (here a SIGTERM then reaches the caller's, a KeyboardInterrupt, not the library's)."""
    def library(signum, frame) -> None:
        raise AssertionError("the library's handler ran")

    before_int = signal.getsignal(signal.SIGINT)
    with terminate_as_interrupt(), signal_handlers_kept():
        signal.signal(signal.SIGTERM, library)
        signal.signal(signal.SIGINT, library)
    assert signal.getsignal(signal.SIGINT) is before_int
    with terminate_as_interrupt():
        with signal_handlers_kept():
            signal.signal(signal.SIGTERM, library)
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
