"""The tram's systemd unit passes systemd-analyze verify; sd_notify reaches a socket."""

from __future__ import annotations

import shutil
import socket
import subprocess
from pathlib import Path

import pytest

from rcas_bringup import systemd

REPO_RCAS = Path(__file__).resolve().parents[3] / 'rcas'


def test_unit_of_a_tram(tmp_path):
    assert systemd.main([str(tmp_path), '--namespace', '/tram_7', '--rcas', str(REPO_RCAS)]) == 0
    unit = tmp_path / 'rcas-tram_7.service'
    text = unit.read_text()
    for line in ('Type=notify', 'WatchdogSec=5', 'Restart=on-failure', 'RestartPreventExitStatus=2',
                 'Environment=RCAS_NO_SETUP=1', f'ExecStart={REPO_RCAS} tram --processes --namespace /tram_7'):
        assert line in text.splitlines(), line
    if shutil.which('systemd-analyze') is None:
        pytest.skip('systemd-analyze is not installed')
    r = subprocess.run(['systemd-analyze', 'verify', str(unit)], capture_output=True, text=True, timeout=60)
    # only complaints about this unit count (the host's own units may have theirs)
    mine = [line for line in (r.stdout + r.stderr).splitlines() if unit.name in line]
    assert r.returncode == 0 and not mine, r.stdout + r.stderr


def test_notify_sends_one_datagram_to_the_socket(tmp_path, monkeypatch):
    path = tmp_path / 'notify'
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
        s.bind(str(path))
        monkeypatch.setenv('NOTIFY_SOCKET', str(path))
        assert systemd.notify('READY=1\nSTATUS=up')
        assert s.recv(4096) == b'READY=1\nSTATUS=up'
    monkeypatch.delenv('NOTIFY_SOCKET')
    assert not systemd.notify('WATCHDOG=1')          # nobody asked: nothing sent


def test_notify_never_blocks_on_a_reader_that_does_not_read(tmp_path, monkeypatch):
    path = tmp_path / 'notify'
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
        s.bind(str(path))
        monkeypatch.setenv('NOTIFY_SOCKET', str(path))
        sent = [systemd.notify('WATCHDOG=1') for _ in range(1000)]     # its queue fills
    assert sent[0] and not sent[-1]
