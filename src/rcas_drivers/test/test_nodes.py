"""The driver nodes as a user runs them: NMEA through a pseudo-terminal, CAN on python-can's
virtual bus (and vcan0 where the kernel has it)."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
from pathlib import Path

import can
import pytest
from geometry_msgs.msg import TwistStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import NavSatFix, NavSatStatus

from rcas_common import ros
from rcas_common.testing import ros_context, spin_until
from rcas_drivers.gnss_node import GnssDriverNode
from rcas_drivers.tacho_node import TachoDriverNode

DATA = Path(__file__).parent / 'data'


def _gnss(ctx, ns: str, *params: Parameter):
    """The GNSS driver in ns and a probe recording its fixes: (node, probe, fixes, executor),
    once the probe's best-effort subscription has matched (an earlier fix would be lost)."""
    node = GnssDriverNode(context=ctx, namespace=ns, parameter_overrides=list(params))
    probe = Node('probe', context=ctx)
    fixes: list[NavSatFix] = []
    probe.create_subscription(NavSatFix, f'{ns}/gnss/fix', fixes.append, ros.SENSOR_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(probe)
    assert spin_until(ex, lambda: node.pub.get_subscription_count() > 0, timeout_s=5.0)
    return node, probe, fixes, ex


def test_nmea_through_a_pseudo_terminal():
    master, slave = os.openpty()
    lines = [line for line in (DATA / 'gpsd-ublox-zed-f9r.nmea').read_text().splitlines() if line.startswith('$')]
    with ros_context() as ctx:
        node, probe, fixes, ex = _gnss(ctx, '/t_gnss', Parameter('port', value=os.ttyname(slave)),
                                       Parameter('stamp', value='gnss'))
        spin_until(ex, lambda: False, timeout_s=0.5)               # the port opened
        noise = [b'\xb5b\x01\x07\x5c\x00' + bytes(range(40)) + b'\r\n',          # UBX binary
                 lines[2][:25].encode() + b'\r\n']                  # a sentence cut short
        for k, line in enumerate(lines):
            os.write(master, line.encode() + b'\r\n')
            if k == 5:
                for n in noise:
                    os.write(master, n)
            if k % 4 == 3:
                spin_until(ex, lambda: False, timeout_s=0.05)       # one epoch at a time, as it comes
        assert spin_until(ex, lambda: len(fixes) == 12, timeout_s=5.0), len(fixes)
        rejected = dict(node.assembler.rejected)
        node.destroy_node()
        probe.destroy_node()
    os.close(master)
    os.close(slave)
    assert {f.status.status for f in fixes} == {NavSatStatus.STATUS_GBAS_FIX}      # RTK float
    assert fixes[1].position_covariance_type == NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    assert fixes[1].position_covariance[0] == pytest.approx(0.077 ** 2)
    assert fixes[0].header.stamp.sec == 1744413248 and fixes[-1].header.stamp.sec == 1744413248 + 11
    # the binary holds a newline (two lines: one without '$', one whose '$' starts garbage)
    assert rejected == {'not an NMEA sentence': 1, 'malformed': 1, 'checksum missing': 1}


def test_a_line_cut_by_a_pause_is_one_sentence():
    # readline gives up after its timeout mid-line (a busy machine, a slow link): the two
    # halves must be joined, not rejected as two malformed sentences
    master, slave = os.openpty()
    lines = [line for line in (DATA / 'gpsd-ublox-neo-m9n-nmea.nmea').read_text().splitlines()
             if line.startswith('$')][:12]
    with ros_context() as ctx:
        node, probe, fixes, ex = _gnss(ctx, '/t_cut', Parameter('port', value=os.ttyname(slave)))
        spin_until(ex, lambda: False, timeout_s=0.5)               # the port opened
        for k, line in enumerate(lines):
            data = (line + '\r\n').encode()
            if 'GGA' in line and k > 4:
                os.write(master, data[:20])
                spin_until(ex, lambda: False, timeout_s=0.35)       # longer than readline's 0.2 s
                os.write(master, data[20:])
            else:
                os.write(master, data)
            if k % 4 == 3:
                spin_until(ex, lambda: False, timeout_s=0.05)
        assert spin_until(ex, lambda: len(fixes) == 3, timeout_s=5.0), (len(fixes), node.assembler.rejected)
        assert node.assembler.rejected == {}
        node.destroy_node()
        probe.destroy_node()
    os.close(master)
    os.close(slave)


@pytest.mark.parametrize('transport', ['tcp', 'udp'])
def test_nmea_over_tcp_and_udp(transport):
    lines = [line for line in (DATA / 'gpsd-ublox-neo-m9n-nmea.nmea').read_text().splitlines()
             if line.startswith('$')][:24]
    port = 20300 + os.getpid() % 300 + (0 if transport == 'tcp' else 1)
    server = None
    if transport == 'tcp':                    # the receiver (or a caster) is the server
        server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(('127.0.0.1', port))
        server.listen(1)
    with ros_context() as ctx:
        node, probe, fixes, ex = _gnss(ctx, '/t_net', Parameter('port', value=f'{transport}://127.0.0.1:{port}'))
        if server is not None:
            server.settimeout(5.0)
            conn, _ = server.accept()
            # pyserial's socket:// open() empties the input after connecting: bytes sent
            # before it returns are dropped (1 run in ~15 lost the first epoch so)
            assert node.reader.open.wait(5.0)
            for k in range(0, len(lines), 4):
                conn.sendall(''.join(line + '\r\n' for line in lines[k:k + 4]).encode())
                spin_until(ex, lambda: False, timeout_s=0.05)
        else:
            assert node.reader.open.wait(5.0)                       # its socket bound
            out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            for k in range(0, len(lines), 4):                       # one datagram per epoch, as they come
                out.sendto(''.join(line + '\r\n' for line in lines[k:k + 4]).encode(), ('127.0.0.1', port))
                spin_until(ex, lambda: False, timeout_s=0.05)
            out.close()
        epochs = len({line.split(',')[1] for line in lines if 'GGA' in line})
        assert spin_until(ex, lambda: len(fixes) == epochs, timeout_s=5.0), (
            len(fixes), epochs, node.assembler.rejected, node.fixes, node.assembler.sentences)
        node.destroy_node()
        probe.destroy_node()
    if server is not None:
        conn.close()
        server.close()
    assert {f.status.status for f in fixes} == {NavSatStatus.STATUS_SBAS_FIX}


def _tacho(ctx, channel: str, interface: str = 'virtual') -> TachoDriverNode:
    return TachoDriverNode(context=ctx, namespace='/t_tacho', parameter_overrides=[
        Parameter('can_interface', value=interface), Parameter('can_channel', value=channel)])


def _drive(ctx, node: TachoDriverNode, send) -> list[TwistStamped]:
    probe = Node('probe', context=ctx)
    got: list[TwistStamped] = []
    probe.create_subscription(TwistStamped, '/t_tacho/tacho/twist', got.append, ros.SENSOR_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(probe)
    assert spin_until(ex, lambda: node.pub.get_subscription_count() > 0, timeout_s=5.0)   # matched
    spin_until(ex, lambda: False, timeout_s=0.3)
    for kmh in (0.0, 10.0, 20.5, 30.0):
        send(0x0CFE6CEE, bytes(6) + int(kmh * 256).to_bytes(2, 'little'))
        spin_until(ex, lambda: False, timeout_s=0.06)
    send(0x0CFE6CEE, bytes(6) + b'\xff\xff')                 # not available
    send(0x0CFE6CEE, bytes(5))                               # wrong length
    send(0x18FEF100, bytes(8))                               # another frame (filtered)
    assert spin_until(ex, lambda: len(got) == 4, timeout_s=3.0), len(got)
    spin_until(ex, lambda: False, timeout_s=0.2)
    probe.destroy_node()
    return got


def test_tachograph_speed_from_the_virtual_bus():
    channel = f'rcas_tacho_{os.getpid()}'
    sender = can.Bus(interface='virtual', channel=channel)
    with ros_context() as ctx:
        node = _tacho(ctx, channel)
        got = _drive(ctx, node, lambda i, d: sender.send(can.Message(arbitration_id=i, data=d,
                                                                       is_extended_id=True)))
        rejected = dict(node.decoder.rejected)
        node.destroy_node()
    sender.shutdown()
    assert [round(g.twist.linear.x * 3.6, 3) for g in got] == [0.0, 10.0, 20.5, 30.0]
    assert all(ros.to_sec(b.header.stamp) > ros.to_sec(a.header.stamp) for a, b in zip(got, got[1:]))
    assert rejected == {'not available': 1, 'wrong length': 1}


def _vcan() -> str | None:
    if shutil.which('ip') is None or os.geteuid() != 0:
        return None
    r = subprocess.run(['ip', 'link', 'add', 'dev', 'rcasvcan0', 'type', 'vcan'], capture_output=True, text=True)
    if r.returncode != 0:
        return None
    subprocess.run(['ip', 'link', 'set', 'up', 'rcasvcan0'], check=True)
    return 'rcasvcan0'


def test_tachograph_speed_from_socketcan_vcan():
    iface = _vcan()
    if iface is None:
        pytest.skip('no vcan here (needs root and the kernel vcan module)')
    try:
        sender = can.Bus(interface='socketcan', channel=iface)
        with ros_context() as ctx:
            node = _tacho(ctx, iface, 'socketcan')
            got = _drive(ctx, node, lambda i, d: sender.send(can.Message(arbitration_id=i, data=d,
                                                                           is_extended_id=True)))
            node.destroy_node()
        sender.shutdown()
        assert [round(g.twist.linear.x * 3.6, 3) for g in got] == [0.0, 10.0, 20.5, 30.0]
    finally:
        subprocess.run(['ip', 'link', 'del', iface], capture_output=True)
