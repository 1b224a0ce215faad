"""Cost of the CAM codec (UPER: pycrate, and the direct reader and writer of common CAMs), measured in one run.

    . scripts/env.sh && python bench/cam_codec.py [--n 2000]
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

from rcas_v2x_bridge.cam_codec import CamFields, _decode_any, _encode, decode_cam, encode_cam


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--n', type=int, default=2000)
    ns = parser.parse_args()
    f = CamFields(1001, 11, 12345, 49.8193888, 18.2516073, 230.0, 1.6, 72.0, 2.0, 10.83, 0.4,
                  'forward', 15.1, 2.48, -2.2, 'publicTransport')
    data = encode_cam(f)
    enc, dec, slow, hit = [], [], [], []
    decode_cam(data)
    for _ in range(ns.n):
        t0 = time.perf_counter()
        encode_cam(f)
        t1 = time.perf_counter()
        decode_cam.__wrapped__(data)          # the decode itself, not its cache
        t2 = time.perf_counter()
        decode_cam(data)
        t3 = time.perf_counter()
        _decode_any(data)                      # pycrate, as for a CAM of another shape
        t4 = time.perf_counter()
        enc.append(t1 - t0)
        dec.append(t2 - t1)
        hit.append(t3 - t2)
        slow.append(t4 - t3)
    e, d, p, h = (statistics.median(x) for x in (enc, dec, slow, hit))
    hf = replace(f, vehicle_role=None)     # no low-frequency container: the fixed shape
    direct, by_pycrate = [], []
    for _ in range(ns.n):
        t0 = time.perf_counter()
        encode_cam(hf)
        t1 = time.perf_counter()
        _encode(hf, by_pycrate=True)
        t2 = time.perf_counter()
        direct.append(t1 - t0)
        by_pycrate.append(t2 - t1)
    w, wp = statistics.median(direct), statistics.median(by_pycrate)
    print(f'CAM of {len(data)} bytes (medians of {ns.n}): encode {e * 1e6:.0f} us; decode {d * 1e6:.1f} us '
          f'read directly, {p * 1e6:.0f} us by pycrate ({p / d:.0f} x); decoding 1000 CAMs/s takes '
          f'{d * 1000 * 100:.1f} % of one core ({p * 1000 * 100:.1f} % by pycrate); the same bytes again '
          f'(another bridge in the process) {h * 1e6:.1f} us')
    print(f'CAM without the low-frequency container ({len(encode_cam(hf))} bytes): encode {w * 1e6:.1f} us '
          f'written directly, {wp * 1e6:.0f} us by pycrate ({wp / w:.0f} x)')


if __name__ == '__main__':
    main()
