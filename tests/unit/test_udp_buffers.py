"""Both ends of a UDP link ask for a receive buffer that rides out a host stall.

The default (208 KiB, about a hundred small datagrams on loopback) overflowed while a
loaded host starved a process at 20x: acks and confirmations were dropped by the kernel
as if the link were lossy (732 datagrams in one dry run beside 10 busy loops).
"""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np

from link import wire
from sim.transport import RECEIVE_BUFFER_BYTES, LinkFaults, LinkSpec, UdpTransport


def _granted_at_least() -> int:
    """What the kernel grants at the least: the request, capped at rmem_max."""
    rmem_max = Path("/proc/sys/net/core/rmem_max")
    cap = int(rmem_max.read_text()) if rmem_max.exists() else RECEIVE_BUFFER_BYTES
    return min(RECEIVE_BUFFER_BYTES, wire.UDP_RECEIVE_BUFFER_BYTES, cap)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_client_socket_asks_for_a_large_receive_buffer():
    link = wire.Wire(f"udpin:127.0.0.1:{_free_port()}")
    try:
        got = link._conn.port.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        assert got >= _granted_at_least()
    finally:
        link.close()


def test_the_simulator_socket_asks_for_a_large_receive_buffer():
    spec = LinkSpec("udpout", "127.0.0.1", _free_port())
    transport = UdpTransport(spec, LinkFaults(), np.random.default_rng(0), lambda: 0.0)
    try:
        got = transport.sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        assert got >= _granted_at_least()
    finally:
        transport.close()
