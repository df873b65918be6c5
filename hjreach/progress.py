"""Progress output for long runs: a tqdm bar on a terminal, plain lines elsewhere, and a heartbeat.

Rules (README "Command line"): no stretch of a long run longer than 5 s prints nothing; a bar
that stops before its total says why (`Bar.finish("converged")`); on a non-terminal (a log file,
CI) progress is whole lines, never carriage returns. tqdm is imported only on a terminal.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, TextIO

#: longest silence of a run with progress on, in seconds (the heartbeat speaks before it)
SILENCE_S = 5.0
_last = [time.monotonic()]


def _stream() -> TextIO:
    return sys.stderr


def touch() -> None:
    """Record that something was just printed (resets the heartbeat)."""
    _last[0] = time.monotonic()


def say(msg: str) -> None:
    """One progress line on stderr."""
    print(msg, file=_stream(), flush=True)
    touch()


def is_terminal() -> bool:
    try:
        return _stream().isatty()
    except (AttributeError, ValueError):
        return False


class Bar:
    """`Bar(total, desc, unit, enabled)`: ``update(n)``, ``set_postfix_str(s)``, ``finish(why)``,
    ``close()``. A tqdm bar on a terminal; on anything else a line at most every 2 s."""

    def __init__(
        self,
        total: float | None,
        desc: str,
        *,
        unit: str = "it",
        enabled: bool = True,
        every_s: float = 2.0,
    ):
        self.total, self.desc, self.unit, self.enabled = total, desc, unit, enabled
        self.n = 0.0
        self._post = ""
        self._t0 = self._shown = time.monotonic()
        self._every = every_s
        self._tqdm: Any = None
        self._closed = False
        if enabled and is_terminal():
            from tqdm.auto import tqdm

            self._tqdm = tqdm(total=total, desc=desc, unit=unit, file=_stream(), leave=False)
        elif enabled:
            say(f"{desc}: started" + (f" (total {total:g} {unit})" if total else ""))

    def _line(self) -> str:
        el = time.monotonic() - self._t0
        if self.total:
            pct = 100.0 * self.n / self.total
            s = f"{self.desc}: {self.n:.4g}/{self.total:.4g} {self.unit} ({pct:.0f} %), {el:.0f} s"
        else:
            s = f"{self.desc}: {self.n:.4g} {self.unit}, {el:.0f} s"
        return s + (f", {self._post}" if self._post else "")

    def update(self, n: float = 1) -> None:
        self.n += n
        if not self.enabled:
            return
        touch()
        if self._tqdm is not None:
            self._tqdm.update(n)
        elif time.monotonic() - self._shown >= self._every:
            self._shown = time.monotonic()
            say(self._line())

    def set_postfix_str(self, s: str, refresh: bool = True) -> None:
        self._post = s
        if self._tqdm is not None:
            self._tqdm.set_postfix_str(s, refresh=refresh)

    def finish(self, why: str) -> None:
        """Close a bar that stopped before its total, saying why (e.g. "converged at tau = 3.2 s")."""
        if self.enabled and not self._closed:
            self._closed = True
            if self._tqdm is not None:
                self._tqdm.close()
            say(
                f"{self.desc}: stopped at {self.n:.4g} of {self.total:.4g} {self.unit}: {why}"
                if self.total
                else f"{self.desc}: stopped: {why}"
            )

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._tqdm is not None:
            self._tqdm.close()
            touch()
        elif self.enabled:
            say(self._line().replace(": ", ": done, ", 1))

    def __enter__(self) -> Bar:  # noqa: PYI034 (Bar is final)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextmanager
def heartbeat(label: str, *, enabled: bool = True, silence_s: float = SILENCE_S) -> Iterator[None]:
    """While the block runs, print "<label>: still working, N s" whenever nothing else was
    printed for `silence_s` (a jit compile, a long solve stage without its own bar)."""
    if not enabled:
        yield
        return
    stop = threading.Event()
    t0 = time.monotonic()
    touch()

    def beat() -> None:
        while not stop.wait(0.5):
            if time.monotonic() - _last[0] >= silence_s - 0.6:
                say(f"{label}: still working, {time.monotonic() - t0:.0f} s")

    th = threading.Thread(target=beat, name="hjreach-heartbeat", daemon=True)
    th.start()
    try:
        yield
    finally:
        stop.set()
        th.join(timeout=1.0)
