"""`grip shell`'s side: connect, send command lines, print the answers.

One-shot (`grip shell status --json`) sends one command and exits 0 when the service said
ok, 1 when it answered with an error, 3 when it could not be reached. Interactive mode
uses readline (stdlib) for history and tab completion of the command names.
"""
from __future__ import annotations

import base64
import json
import os
import socket
import sys
from typing import Any, Dict, List, Optional, TextIO, Tuple

from runtime.shell import protocol as P

EXIT_UNREACHABLE = 3


class ShellClient:
    def __init__(self, path: str, timeout: float = 30.0) -> None:
        self.path = path
        self.timeout = timeout
        self._sock: Optional[socket.socket] = None
        self._buf = b""

    def connect(self) -> "ShellClient":
        if ":" in self.path and not self.path.startswith("/"):   # host:port (TCP, if served)
            host, port = self.path.rsplit(":", 1)
            s = socket.create_connection((host, int(port)), timeout=self.timeout)
        else:
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.settimeout(self.timeout)
            s.connect(self.path)
        self._sock = s
        return self

    def request(self, line: str) -> Dict[str, Any]:
        if self._sock is None:
            self.connect()
        assert self._sock is not None
        self._sock.sendall(P.encode_request(line))
        while b"\n" not in self._buf:
            chunk = self._sock.recv(65536)
            if not chunk:
                raise ConnectionError("the service closed the connection")
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\n", 1)
        return P.decode_response(raw)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> "ShellClient":
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()


def show(resp: Dict[str, Any], as_json: bool, out: TextIO, png_file: Optional[str] = None
         ) -> int:
    if png_file and resp.get("ok"):
        data = (resp.get("data") or {}).get("png_base64")
        if data:
            from runtime.atomicio import atomic_open
            with atomic_open(png_file, "wb") as fh:
                fh.write(base64.b64decode(data))
            resp = dict(resp, text="map written to %s" % png_file,
                        data={"png": png_file})
    if as_json:
        out.write(json.dumps(resp, indent=1) + "\n")
    elif resp.get("ok"):
        if resp.get("text"):
            out.write(resp["text"] + "\n")
    else:
        out.write("error: %s\n" % resp.get("error"))
        if resp.get("usage"):
            out.write("usage: %s\n" % resp["usage"])
    return 0 if resp.get("ok") else 1


def split_png(words: List[str]) -> Tuple[List[str], Optional[str]]:
    """`map --png FILE`: the file is the client's business, the service sends bytes."""
    if words and words[0] == "map" and "--png" in words:
        i = words.index("--png")
        if i + 1 < len(words) and not words[i + 1].startswith("--"):
            return words[:i + 1] + words[i + 2:], words[i + 1]
        return words, "map.png"
    return words, None


def interactive(client: ShellClient, history: str, as_json: bool) -> int:
    try:
        import readline
    except ImportError:  # pragma: no cover - every Linux Python has it
        readline = None  # type: ignore[assignment]
    names: List[str] = []
    try:
        names = client.request("help").get("data", {}).get("commands", [])
    except (OSError, P.ProtocolError):
        pass
    hist = os.path.expanduser(history) if history else ""
    if readline is not None:
        def complete(text: str, state: int) -> Optional[str]:
            opts = [n for n in names if n.startswith(text)]
            return opts[state] if state < len(opts) else None
        readline.set_completer(complete)
        readline.parse_and_bind("tab: complete")
        if hist:
            try:
                readline.read_history_file(hist)
            except OSError:
                pass
    sys.stdout.write("grip shell on %s: `help` lists the commands, Ctrl-D leaves\n"
                     % client.path)
    try:
        while True:
            try:
                line = input("grip> ").strip()
            except EOFError:
                sys.stdout.write("\n")
                return 0
            if not line:
                continue
            if line in ("quit", "exit"):
                return 0
            import shlex
            try:
                words, png = split_png(shlex.split(line))
            except ValueError as exc:
                sys.stdout.write("error: %s\n" % exc)
                continue
            try:
                resp = client.request(" ".join(shlex.quote(w) for w in words))
            except (OSError, P.ProtocolError) as exc:
                sys.stdout.write("connection lost: %s\n" % exc)
                return EXIT_UNREACHABLE
            show(resp, as_json, sys.stdout, png)
    except KeyboardInterrupt:
        sys.stdout.write("\n")
        return 0
    finally:
        if readline is not None and hist:
            try:
                readline.write_history_file(hist)
            except OSError:
                pass
