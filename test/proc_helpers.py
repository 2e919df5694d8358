"""Helpers of the tests that run a child process and read what it prints.

A read from a child's pipe blocks until the child writes or exits, so a test
that loops on ``p.stdout.readline()`` has no deadline at all: a child that
keeps its output in a buffer hangs the test for as long as the child runs.
:class:`LineReader` reads on a thread and waits with a deadline instead.
"""

from __future__ import annotations

import os
import queue
import subprocess
import threading
import time
from pathlib import Path


class LineReader:
    """Collect the lines of ``stream`` (a child's text stdout) on a daemon thread."""

    def __init__(self, stream):
        self.lines: list[str] = []
        self._q: queue.Queue = queue.Queue()
        self._t = threading.Thread(target=self._run, args=(stream,), daemon=True)
        self._t.start()

    def _run(self, stream) -> None:
        for line in iter(stream.readline, ""):
            self._q.put(line)
        self._q.put(None)  # end of stream

    @property
    def text(self) -> str:
        return "".join(self.lines)

    def wait_for(self, needle: str, timeout: float) -> bool:
        """True once a line holding ``needle`` was read; False at the deadline or at end of stream."""
        end = time.monotonic() + timeout
        while not any(needle in line for line in self.lines):
            left = end - time.monotonic()
            if left <= 0:
                return False
            try:
                line = self._q.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            if line is None:
                return any(needle in ln for ln in self.lines)
            self.lines.append(line)
        return True

    def rest(self, timeout: float = 5.0) -> str:
        """Everything printed, after waiting up to ``timeout`` for the end of the stream."""
        self._t.join(timeout)
        while True:
            try:
                line = self._q.get_nowait()
            except queue.Empty:
                break
            if line is not None:
                self.lines.append(line)
        return self.text


def children(pid: int) -> list[int]:
    """The direct children of ``pid`` (Linux /proc)."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


def environ_of(pid: int) -> dict[str, str]:
    """The environment ``pid`` was started with (Linux /proc)."""
    raw = Path(f"/proc/{pid}/environ").read_bytes()
    return dict(kv.split("=", 1) for kv in raw.decode(errors="replace").split("\0") if "=" in kv)


def clean_env(**extra: str) -> dict[str, str]:
    """``os.environ`` without the variables a developer's shell sets and a user's does not."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONUNBUFFERED",)}
    env.update(extra)
    return env


def gone(pid: int) -> bool:
    """``pid`` has exited: no such process, or a zombie (an orphan whose exit nobody has
    collected yet is a zombie, and ``kill(pid, 0)`` still succeeds on it)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] in ("Z", "X")


def wait_gone(pids, timeout: float) -> list[int]:
    """Wait until every pid of ``pids`` is gone; the ones still there at ``timeout``."""
    end = time.monotonic() + timeout
    while True:
        left = [pid for pid in pids if not gone(pid)]
        if not left or time.monotonic() > end:
            return left
        time.sleep(0.1)


def kill_all(pids) -> None:
    """SIGKILL every pid of ``pids`` still there (a failed test leaves nothing running)."""
    import signal

    for pid in pids:
        if not gone(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def stop(p, timeout: float = 10.0) -> None:
    """End the child ``p`` if it still runs: SIGTERM, then SIGKILL after ``timeout``."""
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=timeout)
