"""Shared helpers for integration tests: free loopback ports, real processes that always
die, JSONL readers and a hard per-test deadline.

Integration tests start the real console programs as subprocesses on 127.0.0.1 only.
A test module may set ``TEST_TIMEOUT_S`` to change its deadline (default 60 s).
"""

from __future__ import annotations

import faulthandler
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_TIMEOUT_S = 60.0


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nobody is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _python_module_cmd(module: str, args: Sequence[str]) -> list[str]:
    return [sys.executable, "-m", module, *args]


def stop(proc: subprocess.Popen) -> None:
    """End a process a test started (SIGTERM, then SIGKILL after 5 s)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


@contextmanager
def start_process(cmd: Sequence[str], *, ready_text: str | None = None,
                  ready_timeout_s: float = 10.0, env: dict[str, str] | None = None
                  ) -> Iterator[subprocess.Popen[str]]:
    """Run `cmd` as a real subprocess (stdout/stderr piped) and always kill it afterwards.

    With `ready_text`, wait until a stdout line contains it.
    """
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    proc = subprocess.Popen(list(cmd), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=full_env)
    try:
        if ready_text is not None:
            deadline = time.monotonic() + ready_timeout_s
            while time.monotonic() < deadline:
                line = proc.stdout.readline() if proc.stdout else ""
                if ready_text in line:
                    break
                if not line and proc.poll() is not None:
                    err = proc.stderr.read() if proc.stderr else ""
                    raise RuntimeError(f"{cmd[0]} exited {proc.returncode}: {err.strip()}")
            else:
                raise RuntimeError(f"{cmd!r} not ready within {ready_timeout_s} s")
        yield proc
    finally:
        stop(proc)
        if proc.stderr:
            err = proc.stderr.read()
            if err.strip():  # shown by pytest when the test fails
                print(f"--- stderr of {' '.join(cmd[:3])} (exit {proc.returncode}) ---\n{err}",
                      file=sys.stderr)
        for stream in (proc.stdout, proc.stderr):
            if stream:
                stream.close()


@contextmanager
def start_sim(args: Sequence[str]) -> Iterator[subprocess.Popen[str]]:
    """`python -m sim.cli ARGS` (= sim-vehicle), started and ready; killed on exit."""
    with start_process(_python_module_cmd("sim.cli", args), ready_text="sim-vehicle:") as p:
        yield p


def read_jsonl(path: Path) -> list[dict]:
    """All complete records of a JSONL file (a torn last line is skipped)."""
    records = []
    if not path.exists():
        return records
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


@pytest.fixture(autouse=True)
def _hard_deadline(request: pytest.FixtureRequest) -> Iterator[None]:
    """Fail an integration test that overruns; dump stacks and exit if it hangs for good."""
    if request.node.get_closest_marker("integration") is None:
        yield
        return
    timeout_s = float(getattr(request.module, "TEST_TIMEOUT_S", DEFAULT_TIMEOUT_S))

    def _expired(signum: int, frame: object) -> None:
        raise TimeoutError(f"integration test exceeded its {timeout_s:g} s deadline")

    previous = signal.signal(signal.SIGALRM, _expired)
    signal.setitimer(signal.ITIMER_REAL, timeout_s)
    faulthandler.dump_traceback_later(timeout_s + 15.0, exit=True)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        faulthandler.cancel_dump_traceback_later()
