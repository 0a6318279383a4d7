"""Fixtures the unit tests of the link share."""

import socket

import pytest


@pytest.fixture
def receiver():
    """A socket standing where the vehicle would, for a ``udpout:`` Wire to send to."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5.0)
    yield sock
    sock.close()
