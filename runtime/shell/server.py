"""The debug shell server: the line protocol (protocol.py) on a Unix socket.

The socket is created mode 0660 (umask set around bind, then chmod) and, if
shell.socket_group names one, given to that group; RuntimeDirectory= (systemd) makes its
directory. TCP on 127.0.0.1 only when shell.tcp_port is set. Bounded: at most
shell.max_clients connections (others get one error line and are closed), lines of at
most shell.max_line bytes (a longer one is answered with an error and the connection is
closed, nothing runs). A client that goes away mid-command is harmless: the command
finishes, its answer is dropped.
"""
from __future__ import annotations

import asyncio
import grp
import logging
import os
import stat
from typing import Any, Set

from runtime.shell import protocol as P
from runtime.shell.commands import dispatch

log = logging.getLogger(__name__)


class ShellServer:
    def __init__(self, service: Any, cfg: Any) -> None:
        self.service = service
        self.cfg = cfg
        self.path = os.path.expanduser(cfg.socket_path)
        self._servers: list = []
        self._clients: Set[asyncio.Task] = set()
        self.served = 0
        self.refused = 0

    async def start(self) -> None:
        d = os.path.dirname(self.path)
        if d:
            os.makedirs(d, exist_ok=True)
        if os.path.exists(self.path) or os.path.islink(self.path):
            st = os.lstat(self.path)
            if not stat.S_ISSOCK(st.st_mode):
                raise OSError("%s exists and is not a socket; not replacing it" % self.path)
            os.unlink(self.path)   # a stale socket of a previous run
        old = os.umask(0o117)
        try:
            srv = await asyncio.start_unix_server(self._client, path=self.path,
                                                  limit=self.cfg.max_line + 2)
        finally:
            os.umask(old)
        os.chmod(self.path, 0o660)
        if self.cfg.socket_group:
            try:
                os.chown(self.path, -1, grp.getgrnam(self.cfg.socket_group).gr_gid)
            except (KeyError, PermissionError) as exc:
                log.error("shell socket group %r not applied: %s", self.cfg.socket_group, exc)
        self._servers.append(srv)
        log.info("debug shell on %s (mode 0660)", self.path)
        if self.cfg.tcp_port:
            tcp = await asyncio.start_server(self._client, "127.0.0.1", self.cfg.tcp_port,
                                             limit=self.cfg.max_line + 2)
            self._servers.append(tcp)
            log.warning("debug shell also on tcp 127.0.0.1:%d (no authentication)",
                        self.cfg.tcp_port)

    async def close(self) -> None:
        for s in self._servers:
            s.close()
        for t in list(self._clients):
            t.cancel()
        if self._clients:
            await asyncio.wait(self._clients, timeout=1.0)
        for s in self._servers:
            try:
                await asyncio.wait_for(s.wait_closed(), 1.0)
            except (asyncio.TimeoutError, Exception):
                pass
        self._servers = []
        try:
            if stat.S_ISSOCK(os.lstat(self.path).st_mode):
                os.unlink(self.path)
        except OSError:
            pass

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter
                      ) -> None:
        task = asyncio.current_task()
        if len(self._clients) >= self.cfg.max_clients:
            self.refused += 1
            await self._send(writer, P.error("too many shell clients (%d); try again later"
                                             % self.cfg.max_clients))
            await self._close(writer)
            return
        if task is not None:
            self._clients.add(task)
        try:
            await self._serve(reader, writer)
        except asyncio.CancelledError:
            pass
        except Exception:  # whatever a client does, the service goes on
            log.exception("shell client handler failed")
        finally:
            if task is not None:
                self._clients.discard(task)
            await self._close(writer)

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter
                     ) -> None:
        while True:
            try:
                raw = await reader.readuntil(b"\n")
            except asyncio.IncompleteReadError as exc:
                if not exc.partial.strip():
                    return                      # the client closed: done
                raw = exc.partial               # a last line without newline still counts
            except asyncio.LimitOverrunError:
                await self._send(writer, P.error("line longer than %d bytes; closing"
                                                 % self.cfg.max_line))
                return
            except (ConnectionError, OSError):
                return
            if len(raw) > self.cfg.max_line + 1:
                await self._send(writer, P.error("line longer than %d bytes; closing"
                                                 % self.cfg.max_line))
                return
            try:
                line = P.decode_request(raw)
            except P.ProtocolError as exc:
                resp = P.error(str(exc))
            else:
                if not line:
                    continue
                resp = await dispatch(self.service, line)
            self.served += 1
            if not await self._send(writer, resp):
                return
            if raw and not raw.endswith(b"\n"):
                return

    @staticmethod
    async def _send(writer: asyncio.StreamWriter, resp: Any) -> bool:
        try:
            writer.write(P.encode_response(resp))
            await writer.drain()
            return True
        except (ConnectionError, OSError, RuntimeError):
            return False     # the client went away: its answer is dropped

    @staticmethod
    async def _close(writer: asyncio.StreamWriter) -> None:
        try:
            writer.close()
            await asyncio.wait_for(writer.wait_closed(), 1.0)
        except (ConnectionError, OSError, asyncio.TimeoutError, RuntimeError):
            pass

    @property
    def clients(self) -> int:
        return len(self._clients)
