"""Tests of biped5.live: the viewer page answers, and nothing listens beyond 127.0.0.1."""

from __future__ import annotations

import os
import re
import selectors
import signal
import socket
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path

import pytest

import biped5
from biped5 import live, viz
from biped5.cli import main
from biped5.errors import Biped5Error

URL_LINE = re.compile(r"^viewer at (http://127\.0\.0\.1:(\d+)/static/) \(Ctrl-C to stop\)$")


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    """A short closed-loop walk (0.2 s), saved as a log file."""
    log = biped5.run_walk(biped5.WalkConfig(duration=0.2)).log
    return log.save(tmp_path_factory.mktemp("live") / "walk.npz")


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:  # closed meanwhile
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:["):-1])
    return inodes


def _descendants(pid: int) -> set[int]:
    """pid and every process below it (from each process's parent in /proc/PID/stat)."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # exited meanwhile
            continue
        parents[int(stat.parent.name)] = int(fields[1])
    tree, grew = {pid}, True
    while grew:
        below = {p for p, parent in parents.items() if parent in tree}
        grew = not below <= tree
        tree |= below
    return tree


def _address(hex_address: str, family: int) -> tuple[str, int]:
    """(host, port) from /proc/net/* notation (host as 32-bit words in host byte order)."""
    host, port = hex_address.split(":")
    raw = bytes.fromhex(host)
    raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    return socket.inet_ntop(family, raw), int(port, 16)


def listening_addresses(pid: int) -> set[tuple[str, str, int]]:
    """(protocol, host, port) of every listening TCP socket and bound UDP socket of the
    process tree of pid, from /proc (Linux)."""
    if not Path("/proc/net/tcp").exists():
        pytest.skip("listening sockets are read from /proc (Linux only)")
    inodes = set().union(*(_socket_inodes(p) for p in _descendants(pid)))
    found = set()
    for name, family in (("tcp", socket.AF_INET), ("tcp6", socket.AF_INET6),
                         ("udp", socket.AF_INET), ("udp6", socket.AF_INET6)):
        table = Path(f"/proc/net/{name}")
        if not table.exists():
            continue
        for line in table.read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if inode in inodes and (state == "0A" or name.startswith("udp")):  # 0A: LISTEN
                found.add((name, *_address(local, family)))
    return found


def _get(url: str) -> tuple[int, bytes]:
    with urllib.request.urlopen(url, timeout=10) as response:
        return response.status, response.read()


def test_server_answers_and_listens_on_loopback_only():
    before = listening_addresses(os.getpid())
    server = live.start_server()
    try:
        status, page = _get(server.url)
        assert status == 200 and b"<html" in page.lower()
        opened = listening_addresses(os.getpid()) - before
        http_port = int(server.url.split(":")[2].split("/")[0])
        zmq_port = int(server.zmq_url.rsplit(":", 1)[1])
        assert opened == {("tcp", "127.0.0.1", http_port), ("tcp", "127.0.0.1", zmq_port)}
    finally:
        server.close()
    assert not server.running
    assert listening_addresses(os.getpid()) - before == set()


def test_server_on_a_taken_port_is_a_biped5_error():
    with live.start_server() as server:
        port = int(server.url.split(":")[2].split("/")[0])
        before = listening_addresses(os.getpid())
        with pytest.raises(Biped5Error, match=f"127.0.0.1:{port}"):
            live.start_server(port)
        assert listening_addresses(os.getpid()) == before  # nothing left open


def test_loop_walk_plays_until_the_server_stops(log_path):
    server = live.start_server()
    stopper = threading.Timer(0.5, server.close)
    stopper.start()
    try:
        with pytest.raises(Biped5Error, match="server stopped"):
            viz.loop_walk(server, biped5.WalkLog.read(log_path), speed=4.0)
    finally:
        stopper.cancel()
        server.close()


def test_view_bad_log_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "bad.npz").write_text("not a log")
    for path in (tmp_path / "missing.npz", tmp_path / "bad.npz"):
        assert main(["view", str(path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("biped5: error: ") and err.count("\n") == 1


def _read_line(stream, timeout: float) -> str:
    with selectors.DefaultSelector() as selector:
        selector.register(stream, selectors.EVENT_READ)
        if not selector.select(timeout):
            raise TimeoutError(f"no output within {timeout} s")
    return stream.readline()


def test_view_command_serves_on_loopback_and_stops_on_ctrl_c(log_path, terminal_sigint):
    env = dict(os.environ, PYTHONPATH=str(Path(biped5.__file__).parents[1]))
    command = [sys.executable, "-m", "biped5.cli", "view", str(log_path), "--speed", "4"]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True,
                            preexec_fn=terminal_sigint)
    try:
        line = _read_line(proc.stdout, timeout=30).rstrip("\n")
        match = URL_LINE.match(line)
        assert match, f"unexpected first line {line!r}; stderr: {proc.stderr.read() if proc.poll() is not None else ''}"
        assert _get(match[1])[0] == 200
        addresses = listening_addresses(proc.pid)
        assert ("tcp", "127.0.0.1", int(match[2])) in addresses
        assert len(addresses) == 2  # the page and websocket, and the ZMQ command socket
        assert {host for _, host, _ in addresses} == {"127.0.0.1"}
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130
    assert out == ""  # the URL line was the only one
    assert "Traceback" not in err
    assert err.strip() == "biped5: viewer stopped"
