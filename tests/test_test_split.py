"""The marker split (`make test` runs the tests not marked slow, `make test-all` all): a test that is not marked
slow cannot start a process of the project, so the quick loop never runs a CLI (``tests/conftest.py``)."""

import ctypes.util
import subprocess
import sys

import pytest


def test_a_test_not_marked_slow_cannot_start_a_process():
    with pytest.raises(
        RuntimeError, match=r"is not marked slow but started a process.*mark it @pytest\.mark\.slow"
    ):
        subprocess.run([sys.executable, "-c", "pass"], check=True)


def test_a_librarys_own_probe_of_the_system_is_not_the_tests_process():
    """ctypes looks libraries up with ``ldconfig`` (a process it starts, not the test): allowed."""
    assert ctypes.util.find_library("c") is not None


@pytest.mark.slow
def test_a_slow_test_may_start_one():
    subprocess.run([sys.executable, "-c", "pass"], check=True)
