"""Deployment under systemd: the unit of a tram's supervisor, and sd_notify.

    ./rcas units OUT_DIR [--namespace /tram_1] [--params FILE] [--user USER]

writes ``rcas-<tram>.service``: one supervisor (``rcas_tram --processes``) per tram,
``Type=notify`` (READY when every node has started), a systemd watchdog fed by the
supervisor's loop, ``Restart=on-failure`` for a crash loop the supervisor gave up on,
and no restart for a refused configuration (exit 2). The supervisor restarts single
nodes itself, faster than systemd would restart the whole graph.
"""

from __future__ import annotations

import argparse
import os
import shlex
import socket
import sys
from pathlib import Path

from rcas_common.ros import CONFIG_EXIT

WATCHDOG_S = 5


def notify(message: str) -> bool:
    """Send an sd_notify message (READY=1, WATCHDOG=1, STATUS=...) if systemd asked for it.

    The protocol is one datagram to the socket named by $NOTIFY_SOCKET ('@' = the
    abstract namespace); without the variable there is nobody to tell and nothing is sent.
    """
    path = os.environ.get('NOTIFY_SOCKET')
    if not path:
        return False
    address = '\0' + path[1:] if path.startswith('@') else path
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
            s.setblocking(False)    # a reader that does not read must never stall the supervisor
            s.connect(address)
            s.sendall(message.encode())
    except OSError:                 # includes BlockingIOError: its queue is full
        return False
    return True


def unit_name(namespace: str) -> str:
    return 'rcas-' + (namespace.strip('/').replace('/', '-') or 'tram') + '.service'


def unit_text(namespace: str, rcas: Path, params: Path | None = None, user: str | None = None) -> str:
    """The unit of one tram's supervisor (``rcas`` is the repository's command script)."""
    cmd = [str(rcas), 'tram', '--processes', '--namespace', namespace]
    if params is not None:
        cmd += ['--params', str(params)]
    lines = [
        '[Unit]',
        f'Description=RCAS collision warning of tram {namespace} (supervised node graph)',
        'After=network-online.target',
        'Wants=network-online.target',
        # a crash loop the supervisor gave up on: systemd tries the whole graph 3 times in 5 min
        'StartLimitIntervalSec=300',
        'StartLimitBurst=3',
        '',
        '[Service]',
        'Type=notify',
        'NotifyAccess=main',
        'Environment=RCAS_NO_SETUP=1',      # built once at installation, not at every start
        f'ExecStart={shlex.join(cmd)}',
        f'WorkingDirectory={rcas.parent}',
        'Restart=on-failure',
        'RestartSec=2',
        f'RestartPreventExitStatus={CONFIG_EXIT}',
        f'WatchdogSec={WATCHDOG_S}',
        'TimeoutStartSec=60',
        'KillSignal=SIGINT',
        'TimeoutStopSec=15',
    ]
    if user:
        lines.append(f'User={user}')
    lines += ['', '[Install]', 'WantedBy=multi-user.target', '']
    return '\n'.join(lines)


def main(args: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description='Write the systemd unit of a tram.')
    parser.add_argument('out', type=Path)
    parser.add_argument('--namespace', default='/tram_1')
    parser.add_argument('--params', type=Path, default=None)
    parser.add_argument('--user', default=None)
    parser.add_argument('--rcas', type=Path, default=None, help='the rcas command (default: this checkout)')
    ns = parser.parse_args(args)
    rcas = (ns.rcas or Path(os.environ.get('RCAS_ROOT', Path.cwd())) / 'rcas').resolve()
    ns.out.mkdir(parents=True, exist_ok=True)
    path = ns.out / unit_name(ns.namespace)
    path.write_text(unit_text(ns.namespace, rcas, ns.params.resolve() if ns.params else None, ns.user))
    print(path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
