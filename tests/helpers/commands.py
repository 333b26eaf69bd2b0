"""Running the `utsim` command as a user would, and finding what this test session started."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import psutil
import zstandard
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

ROOT = Path(__file__).resolve().parents[2]
SESSION = os.getpid()
SESSION_TAG = "UTSIM_TEST_SESSION"
"""Every process this test session starts inherits SESSION in this environment variable, so the
orphan checks see only the session's own processes, never another program's on the machine."""
os.environ[SESSION_TAG] = str(SESSION)


def chunks_at_level(data: bytes, level: int) -> bool:
    """Whether every chunk of the MCAP `data` is exactly what zstd makes of its contents at `level`."""
    chunks = [r for r in StreamReader(io.BytesIO(data), emit_chunks=True).records if isinstance(r, Chunk)]
    raw = [zstandard.decompress(c.data, max_output_size=c.uncompressed_size) for c in chunks]
    return bool(chunks) and [c.data for c in chunks] == [zstandard.ZstdCompressor(level=level).compress(r) for r in raw]


def rid(name: str) -> str:
    """A run id unique to this test session (several suites may share a machine and its process table)."""
    return f"{name}-{SESSION}"
BASIC = ROOT / "scenarios" / "paper" / "basic.xml"


def utsim(args: Sequence[str], timeout_s: float = 240.0, **kwargs: object) -> subprocess.CompletedProcess[str]:
    """Run the `utsim` command as a user would (same interpreter as the tests)."""
    return subprocess.run([sys.executable, "-m", "utsim", *args], capture_output=True, text=True,
                          timeout=timeout_s, cwd=ROOT, **kwargs)  # type: ignore[call-overload]


def start_argv(argv: Sequence[str], log: Path) -> subprocess.Popen[bytes]:
    """Start a command in its own session with its output in `log` (the caller stops it)."""
    with open(log, "wb") as stream:
        return subprocess.Popen(list(argv), cwd=ROOT, stdout=stream, stderr=subprocess.STDOUT, start_new_session=True)


def start(args: Sequence[str], log: Path) -> subprocess.Popen[bytes]:
    """Start `utsim ARGS...` (one service, as on its own machine) with its output in `log`."""
    return start_argv([sys.executable, "-m", "utsim", *args], log)


def on_a_terminal(args: Sequence[str], timeout_s: float = 120.0) -> tuple[int, str]:
    """Run `utsim ARGS...` with its output on a pseudo-terminal, as in a user's shell: (exit code, what it showed)."""
    import pty

    leader, follower = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "utsim", *args], cwd=ROOT, stdin=subprocess.DEVNULL,
                            stdout=follower, stderr=follower)
    os.close(follower)
    shown = b""
    try:
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:  # the other end closed: the command is over
                break
            if not chunk:
                break
            shown += chunk
    finally:
        os.close(leader)
    return proc.wait(timeout_s), shown.decode(errors="replace")


def processes_mentioning(text: str) -> list[psutil.Process]:
    """Processes this test session started (their environment says so) whose command line mentions `text`."""
    found = []
    for proc in psutil.process_iter(["cmdline"]):
        try:
            if (proc.pid != SESSION and any(text in part for part in (proc.info["cmdline"] or []))
                    and proc.environ().get(SESSION_TAG) == str(SESSION)):
                found.append(proc)
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            continue
    return found
