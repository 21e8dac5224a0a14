"""A Ctrl-C while a numba kernel compiles is delivered after the compile, not inside numba/llvmlite."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

from rina_logs.jit import KERNELS, sigint_deferred


def test_a_sigint_during_the_deferred_call_arrives_after_it_returns() -> None:
    """In a child process the call sends itself SIGINT and keeps working: it finishes, then the interrupt comes."""
    code = textwrap.dedent(
        """
        import os, signal, threading, time
        from rina_logs.jit import sigint_deferred

        # as the CLI does: a process started in the background (CI under nohup) inherits an ignored SIGINT
        signal.signal(signal.SIGINT, signal.default_int_handler)

        def compile_like():
            # from another thread, as a process-directed Ctrl-C may reach any thread
            threading.Thread(target=os.kill, args=(os.getpid(), signal.SIGINT)).start()
            time.sleep(0.2)
            total = sum(range(100_000))  # work after the signal: must run to the end
            print("finished", total, flush=True)
            return total

        try:
            sigint_deferred(compile_like)()
            print("no interrupt", flush=True)
        except KeyboardInterrupt:
            print("interrupted after", flush=True)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False)
    assert out.stdout.splitlines() == ["finished 4999950000", "interrupted after"], out.stderr
    assert "Traceback" not in out.stderr


def test_the_sigint_handler_is_held_only_while_the_call_runs() -> None:
    before = signal.getsignal(signal.SIGINT)
    seen = []
    assert sigint_deferred(lambda: seen.append(signal.getsignal(signal.SIGINT)))() is None
    assert seen and seen[0] is not before
    assert signal.getsignal(signal.SIGINT) is before


def test_every_kernel_compiles_with_sigint_deferred() -> None:
    import rina_logs.orientation  # noqa: F401  (a module with kernels)

    assert KERNELS
    assert all(k.__dict__.get("_compile_for_args") is not None for k in KERNELS)
