"""The simulated Ping360's links: a UDP socket (replies to the last sender) and a pseudo-terminal."""
from __future__ import annotations

import errno
import os
import select
import socket
import time
import tty
from pathlib import Path

from auvplume.ping360 import messages as m

LOOP_POLL_S = 0.1  # how often blocking loops look at their stop flag




class _UdpLink:
    """A UDP socket; replies go to whoever sent the last datagram."""

    def __init__(self, host: str, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(LOOP_POLL_S)
        self.address: tuple[str, int] = self.sock.getsockname()
        self.peer: tuple[str, int] | None = None
        self.parser = m.FrameParser()

    def receive(self) -> list[bytes]:
        try:
            data, peer = self.sock.recvfrom(65536)
        except socket.timeout:
            return []
        if peer != self.peer:
            self.peer, self.parser = peer, m.FrameParser()
        return self.parser.feed(data)

    def send(self, frame: bytes) -> None:
        if self.peer is not None:
            self.sock.sendto(frame, self.peer)

    def close(self) -> None:
        self.sock.close()

    def describe(self) -> str:
        return f"udp {self.address[0]}:{self.address[1]}"


class _PtyLink:
    """A pseudo-terminal: drivers open ``path`` (or the ``link`` symlink) as a serial port.

    Writes never block the device: with nobody reading, bytes are dropped as on a real wire.
    """

    WRITE_TIMEOUT_S = 0.5

    def __init__(self, link: str | Path | None = None):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self.link = Path(link) if link else None
        if self.link is not None:
            if self.link.is_symlink():
                self.link.unlink()
            elif self.link.exists():
                os.close(self.master)
                os.close(self.slave)
                raise FileExistsError(f"{self.link} exists and is not a symlink; not replacing it")
            self.link.symlink_to(self.path)
        self.parser = m.FrameParser()
        self.dropped_bytes = 0

    def receive(self) -> list[bytes]:
        ready, _, _ = select.select([self.master], [], [], LOOP_POLL_S)
        if not ready:
            return []
        try:
            data = os.read(self.master, 65536)
        except BlockingIOError:
            return []
        except OSError as exc:
            if exc.errno == errno.EIO:  # no slave side open at this instant
                time.sleep(LOOP_POLL_S)
                return []
            raise
        return self.parser.feed(data)

    def send(self, frame: bytes) -> None:
        view = memoryview(frame)
        deadline = time.monotonic() + self.WRITE_TIMEOUT_S
        while view:
            try:
                view = view[os.write(self.master, view):]
            except BlockingIOError:
                left = deadline - time.monotonic()
                if left <= 0 or not select.select([], [self.master], [], left)[1]:
                    self.dropped_bytes += len(view)
                    return

    def close(self) -> None:
        if self.link is not None and self.link.is_symlink() and os.readlink(self.link) == self.path:
            self.link.unlink()
        os.close(self.master)
        os.close(self.slave)

    def describe(self) -> str:
        return f"serial {self.path}" + (f" (link {self.link})" if self.link else "")
