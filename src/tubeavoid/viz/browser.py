"""Drive headless Chromium over the DevTools protocol (stdlib only): open a page,
wait until it reports ready, read its console, evaluate JavaScript, take screenshots.

Used by the replay's browser test and benchmark. The protocol runs over a pipe
(``--remote-debugging-pipe``: JSON messages separated by NUL bytes on file
descriptors 3 and 4 of the browser), so no websocket library is needed.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

__all__ = ["chromium_path", "file_url", "Browser", "BrowserError"]

_CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _high_fd(fd: int) -> int:
    """Duplicate ``fd`` to a descriptor >= 10 and close the original."""
    import fcntl

    high = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(fd)
    return high


def chromium_path() -> str | None:
    """Path of a Chromium/Chrome executable on PATH, or None."""
    for name in _CANDIDATES:
        found = shutil.which(name)
        if found:
            return found
    return None


class BrowserError(RuntimeError):
    """The browser failed, or a command timed out or returned an error."""


class Browser:
    """One headless Chromium with one page, driven over the DevTools pipe.

    Parameters
    ----------
    width, height : int
        Viewport, CSS pixels.
    executable : str, optional
        Browser executable; default :func:`chromium_path`.

    Use as a context manager; ``console`` collects every console message and
    uncaught exception of the page as ``(level, text)``.
    """

    def __init__(self, width: int = 1400, height: int = 800, executable: str | None = None):
        exe = executable or chromium_path()
        if exe is None:
            raise BrowserError("no chromium executable on PATH")
        self._profile = tempfile.mkdtemp(prefix="tubeavoid-chromium-")
        # The protocol wants the browser's fds 3 (commands in) and 4 (replies out). The
        # pipe ends are moved above 9 first, so that the dup2 calls in the child cannot
        # clobber each other; they are close-on-exec, so only fds 3 and 4 reach the
        # browser (Python opens every other fd non-inheritable, PEP 446).
        to_child_r, to_child_w = (_high_fd(fd) for fd in os.pipe())
        from_child_r, from_child_w = (_high_fd(fd) for fd in os.pipe())

        def _fds() -> None:  # runs in the child before exec
            os.dup2(to_child_r, 3)
            os.dup2(from_child_w, 4)

        args = [
            exe, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
            "--hide-scrollbars", "--mute-audio", "--no-first-run", "--no-default-browser-check",
            "--disable-extensions", "--disable-background-networking",
            "--disable-dev-shm-usage",  # containers often have a small /dev/shm
            "--remote-debugging-pipe", f"--user-data-dir={self._profile}",
            f"--window-size={width},{height}", "about:blank",
        ]
        self._proc = subprocess.Popen(
            args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, close_fds=False, preexec_fn=_fds,
        )
        os.close(to_child_r)
        os.close(from_child_w)
        self._out = os.fdopen(to_child_w, "wb", buffering=0)
        self._in = os.fdopen(from_child_r, "rb", buffering=0)
        self._next_id = 0
        self._replies: dict[int, dict] = {}
        self._lock = threading.Condition()
        self.console: list[tuple[str, str]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._size = (width, height)
        self._session = ""
        try:
            self._session = self._attach()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------ protocol
    def _read(self) -> None:
        buf = b""
        while True:
            chunk = self._in.read(65536)
            if not chunk:
                break
            buf += chunk
            *messages, buf = buf.split(b"\0")
            for raw in messages:
                msg = json.loads(raw)
                if "id" in msg:
                    with self._lock:
                        self._replies[msg["id"]] = msg
                        self._lock.notify_all()
                else:
                    self._on_event(msg)

    def _on_event(self, msg: dict) -> None:
        method, params = msg.get("method"), msg.get("params", {})
        if method == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in params["args"])
            self.console.append((params["type"], text))
        elif method == "Runtime.exceptionThrown":
            d = params["exceptionDetails"]
            text = d.get("exception", {}).get("description") or d.get("text", "")
            self.console.append(("exception", text))
        elif method == "Log.entryAdded":
            e = params["entry"]
            self.console.append((e["level"], f"{e.get('source', '')}: {e.get('text', '')}"))

    def send(self, method: str, params: dict | None = None, timeout: float = 30.0,
             session: bool = True) -> dict:
        """Send one command and return its result (raises on a protocol error)."""
        with self._lock:
            self._next_id += 1
            mid = self._next_id
        msg: dict[str, Any] = {"id": mid, "method": method, "params": params or {}}
        if session and self._session:
            msg["sessionId"] = self._session
        self._out.write(json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        with self._lock:
            while mid not in self._replies:
                left = deadline - time.monotonic()
                if left <= 0 or self._proc.poll() is not None:
                    raise BrowserError(f"{method}: no reply within {timeout} s")
                self._lock.wait(min(left, 0.5))
            reply = self._replies.pop(mid)
        if "error" in reply:
            raise BrowserError(f"{method}: {reply['error']}")
        return reply.get("result", {})

    def _attach(self) -> str:
        targets = self.send("Target.getTargets", session=False)["targetInfos"]
        pages = [t for t in targets if t["type"] == "page"]
        if pages:
            target = pages[0]["targetId"]
        else:
            target = self.send("Target.createTarget", {"url": "about:blank"},
                               session=False)["targetId"]
        session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True},
                            session=False)["sessionId"]
        self._session = session
        for domain in ("Page", "Runtime", "Log"):
            self.send(f"{domain}.enable")
        w, h = self._size
        self.send("Emulation.setDeviceMetricsOverride",
                  {"width": w, "height": h, "deviceScaleFactor": 1, "mobile": False})
        return session

    # ---------------------------------------------------------------- page
    def evaluate(self, expression: str, timeout: float = 30.0) -> Any:
        """Value of a JavaScript expression in the page (promises are awaited)."""
        res = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                             "awaitPromise": True}, timeout=timeout)
        if "exceptionDetails" in res:
            raise BrowserError(f"evaluate {expression!r}: {res['exceptionDetails']}")
        return res["result"].get("value")

    def open(self, url: str, ready: str, timeout: float = 30.0) -> float:
        """Load ``url`` afresh and wait until the expression ``ready`` is true.

        Returns
        -------
        float
            Wall time from the navigation command to ready, s.
        """
        # through about:blank, so that a URL differing only in its #fragment loads anew
        self.send("Page.navigate", {"url": "about:blank"})
        blank_by = time.perf_counter() + timeout
        while self.evaluate("location.href") != "about:blank":
            if time.perf_counter() > blank_by:
                raise BrowserError("about:blank did not load")
            time.sleep(0.01)
        t0 = time.perf_counter()
        self.send("Page.navigate", {"url": url})
        deadline = t0 + timeout
        while time.perf_counter() < deadline:
            try:
                if self.evaluate(f"!!({ready})", timeout=5.0):
                    return time.perf_counter() - t0
            except BrowserError:
                pass  # the new document is not there yet
            time.sleep(0.02)
        raise BrowserError(f"{url}: not ready within {timeout} s")

    def cpu_seconds(self) -> float | None:
        """CPU time (user + system) used so far by the browser's live processes, s.

        Read from ``/proc`` (Linux; None elsewhere). Processes that already
        exited are not counted.
        """
        clock = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        proc = Path("/proc")
        if not proc.is_dir():
            return None
        parent: dict[int, int] = {}
        ticks: dict[int, int] = {}
        for d in proc.iterdir():
            if not d.name.isdigit():
                continue
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rindex(")") + 2:].split()
            parent[int(d.name)] = int(fields[1])
            ticks[int(d.name)] = int(fields[11]) + int(fields[12])
        root = self._proc.pid
        total = 0
        for pid, t in ticks.items():
            p = pid
            while p > 1 and p != root:
                p = parent.get(p, 0)
            if p == root:
                total += t
        return total / clock

    def screenshot(self) -> bytes:
        """PNG of the viewport."""
        data = self.send("Page.captureScreenshot", {"format": "png"})["data"]
        return base64.b64decode(data)

    def close(self) -> None:
        """Close the browser and remove its temporary profile."""
        try:
            if self._proc.poll() is None:
                try:
                    self.send("Browser.close", session=False, timeout=5.0)
                except BrowserError:
                    pass
                try:
                    self._proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self._proc.kill()
                    self._proc.wait()
        finally:
            for f in (self._out, self._in):
                try:
                    f.close()
                except OSError:
                    pass
            shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def file_url(path: str | Path, fragment: str = "") -> str:
    """``file://`` URL of a local file, with an optional ``#fragment``."""
    url = Path(path).resolve().as_uri()
    return f"{url}#{fragment}" if fragment else url
