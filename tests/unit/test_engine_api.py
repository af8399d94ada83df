"""xval.engine_api: JSON text of summaries, and a Ctrl-C that a swallowed exception cannot lose."""
from __future__ import annotations

import json
import math
import os
import signal

import numpy as np
import pytest

from xval import engine_api as api


def test_json_text_is_strict_json_with_nulls():
    text = api.json_text({"a": math.nan, "b": np.float64(1.5), "c": np.arange(3), "d": [np.inf, 2]})
    assert json.loads(text) == {"a": None, "b": 1.5, "c": [0, 1, 2], "d": [None, 2]}
    assert "NaN" not in text and text.endswith("\n")


def test_a_swallowed_keyboard_interrupt_is_raised_again():
    """Python raises KeyboardInterrupt in whatever code runs next; a weakref callback that
    runs then swallows it ("Exception ignored in ...") — seen stopping NSCD runs in a sweep.
    The flag set by the handler makes the engines' next check raise it anyway."""
    old = signal.getsignal(signal.SIGINT)
    try:
        api._INTERRUPT["requested"] = False
        signal.signal(signal.SIGINT, signal.default_int_handler)  # not as inherited (maybe ignored)
        api.install_interrupt_flag()
        api.raise_if_interrupted()  # nothing yet
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # give the handler a bytecode boundary to run at
                pass
        except KeyboardInterrupt:
            pass  # swallowed, as a __del__ or weakref callback would
        with pytest.raises(KeyboardInterrupt):
            api.raise_if_interrupted()
    finally:
        api._INTERRUPT["requested"] = False
        signal.signal(signal.SIGINT, old)


def test_an_inherited_ignored_sigint_is_kept_unless_a_sweep_asks(monkeypatch):
    old = signal.getsignal(signal.SIGINT)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        monkeypatch.delenv("XVAL_HANDLE_SIGINT", raising=False)
        api.install_interrupt_flag()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        monkeypatch.setenv("XVAL_HANDLE_SIGINT", "1")  # what xval sweep sets for its jobs
        api.install_interrupt_flag()
        assert callable(signal.getsignal(signal.SIGINT))
    finally:
        api._INTERRUPT["requested"] = False
        signal.signal(signal.SIGINT, old)
