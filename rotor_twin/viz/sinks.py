"""Where the recording goes: an .rrd file, a local native viewer, a local web viewer.

rerun's in-process ``serve_grpc`` / ``spawn`` listen on 0.0.0.0; here every server is the
``rerun`` binary of the installed rerun-sdk started with ``--bind 127.0.0.1``, and the
recording streams to it over gRPC (``GrpcSink``):

* ``save``: ``rr.FileSink(path)`` (combinable with the others);
* ``spawn``: a native viewer (``rerun --port P --bind 127.0.0.1``), detached so it stays open
  after the bridge stops; reused if one already listens on the port; refused without a
  display (``DISPLAY`` / ``WAYLAND_DISPLAY``);
* ``serve``: ``rerun --serve-web --bind 127.0.0.1 --port G --web-viewer-port W`` (a gRPC proxy
  and the web viewer's files), stopped with the bridge; :attr:`Sinks.url` is the address to
  open in a browser on this machine.

``memory_limit`` (default 25 % of RAM) caps the spawned viewer (``--memory-limit``) or the
server's buffer for late-joining browsers (``--server-memory-limit``); beyond it rerun drops
the oldest data, so a long live session cannot exhaust the memory.
"""

from __future__ import annotations

import logging
import os
import socket
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

from rotor_twin.errors import InputError

_log = logging.getLogger(__name__)

__all__ = ["Sinks", "rerun_binary", "free_port", "port_open", "has_display"]

HOST = "127.0.0.1"


def rerun_binary() -> str:
    """Path of the ``rerun`` executable bundled with rerun-sdk."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).with_name("rerun")
        if exe.is_file():
            return str(exe)
    except ImportError:
        pass
    from shutil import which

    exe = which("rerun")
    if exe is None:
        raise InputError(
            "cannot find the rerun viewer executable (is rerun-sdk installed in this environment?)"
        )
    return exe


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def port_open(port: int, host: str = HOST, timeout: float = 0.2) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def has_display(env=None) -> bool:
    env = os.environ if env is None else env
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def _wait_listening(proc, port, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if port_open(port):
            return
        if proc.poll() is not None:
            err = (
                (proc.stderr.read() if proc.stderr else b"")
                .decode("utf-8", "replace")
                .strip()
                .splitlines()
            )
            tail = err[-1] if err else f"exit code {proc.returncode}"
            raise InputError(f"{what} did not start: {tail}")
        time.sleep(0.05)
    raise InputError(f"{what} did not listen on {HOST}:{port} within {timeout:g} s")


class Sinks:
    """The chosen outputs. Build with :meth:`open`; pass ``sinks`` to ``rec.set_sinks``;
    :meth:`close` flushes and stops what was started here (not a spawned viewer)."""

    def __init__(self):
        self.sinks: list = []
        self.save_path: Path | None = None
        self.url: str | None = None  # web viewer address (serve)
        self.grpc_url: str | None = None  # proxy address (serve / spawn)
        self.server: subprocess.Popen | None = None
        self.viewer_pid: int | None = None
        self.notes: list[str] = []

    @classmethod
    def open(
        cls,
        save=None,
        spawn: bool = False,
        serve: bool = False,
        grpc_port: int | None = None,
        web_port: int | None = None,
        memory_limit: str = "25%",
    ) -> Sinks:
        import rerun as rr

        if not (save or spawn or serve):
            raise InputError(
                "choose an output: --save FILE.rrd, --spawn (local viewer) and/or "
                "--serve (web viewer)"
            )
        if spawn and serve:
            raise InputError(
                "--spawn and --serve: choose one viewer (both may be combined with --save)"
            )
        self = cls()
        try:
            if save:
                p = Path(save)
                if p.suffix.lower() != ".rrd":
                    raise InputError(f"--save {str(save)!r}: the file name must end in .rrd")
                if p.exists() and p.is_dir():
                    raise InputError(f"--save {str(save)!r}: is a directory")
                p.parent.mkdir(parents=True, exist_ok=True)
                self.save_path = p
                self.sinks.append(rr.FileSink(str(p)))
            if spawn:
                self._spawn(9876 if grpc_port is None else (grpc_port or free_port()), memory_limit)
                self.sinks.append(rr.GrpcSink(self.grpc_url))
            if serve:
                self._serve(
                    grpc_port if grpc_port is not None else 9876,
                    web_port if web_port is not None else 9090,
                    memory_limit,
                )
                self.sinks.append(rr.GrpcSink(self.grpc_url))
        except BaseException:
            self._stop_server()
            raise
        return self

    def _spawn(self, port: int, memory_limit: str) -> None:
        self.grpc_url = f"rerun+http://{HOST}:{port}/proxy"
        if port_open(port):
            self.notes.append(f"a viewer already listens on {HOST}:{port}: streaming to it")
            return
        if not has_display():
            raise InputError(
                "--spawn: no display (DISPLAY / WAYLAND_DISPLAY unset), a local viewer "
                "cannot start; "
                "use --serve (web viewer on 127.0.0.1) or --save FILE.rrd"
            )
        cmd = [
            rerun_binary(),
            "--port",
            str(port),
            "--bind",
            HOST,
            "--expect-data-soon",
            "--memory-limit",
            memory_limit,
        ]
        proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,
        )
        _wait_listening(proc, port, 15.0, "the local rerun viewer")
        proc.stderr.close()
        self.viewer_pid = proc.pid
        self.notes.append(
            f"rerun viewer started (pid {proc.pid}, {HOST}:{port}); it stays open "
            f"after this command"
        )

    def _serve(self, grpc_port: int, web_port: int, memory_limit: str) -> None:
        grpc_port = grpc_port or free_port()
        web_port = web_port or free_port()
        for port, opt in ((grpc_port, "--grpc-port"), (web_port, "--web-port")):
            if port_open(port):
                raise InputError(
                    f"{opt} {port}: {HOST}:{port} is already in use (another viewer?); pass "
                    f"another port "
                    f"or 0 for a free one"
                )
        cmd = [
            rerun_binary(),
            "--serve-web",
            "--bind",
            HOST,
            "--port",
            str(grpc_port),
            "--web-viewer-port",
            str(web_port),
            "--server-memory-limit",
            memory_limit,
        ]
        self.server = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,
        )
        _wait_listening(self.server, grpc_port, 15.0, "the rerun web-viewer server")
        _wait_listening(self.server, web_port, 15.0, "the rerun web-viewer server")
        self.server.stderr.close()
        self.grpc_url = f"rerun+http://{HOST}:{grpc_port}/proxy"
        self.url = f"http://{HOST}:{web_port}/?url=" + urllib.parse.quote(self.grpc_url, safe="")

    def describe(self) -> list[str]:
        out = list(self.notes)
        if self.save_path is not None:
            out.append(f"writing {self.save_path} (open it with: rerun {self.save_path})")
        if self.url is not None:
            out.append(f"web viewer: {self.url}")
        return out

    def _stop_server(self) -> None:
        p, self.server = self.server, None
        if p is None or p.poll() is not None:
            return
        p.terminate()
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)

    def close(self, rec=None, keep_serving_s: float = 0.0) -> None:
        """Flush ``rec`` and stop the web-viewer server started here (after ``keep_serving_s``)."""
        if rec is not None:
            try:
                rec.flush(timeout_sec=10.0)
            except TypeError:
                rec.flush()
            try:
                rec.disconnect()
            except Exception as err:  # noqa: BLE001 - the stream is closed either way
                _log.debug("rerun disconnect failed: %s", err)
        if self.server is not None and keep_serving_s > 0:
            time.sleep(keep_serving_s)
        self._stop_server()


if __name__ == "__main__":  # pragma: no cover - manual check
    print(rerun_binary(), has_display(), file=sys.stderr)
