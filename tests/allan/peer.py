"""gyrolat allan against allantools (the peer most people use), on the same capture.

    python3 peer.py CAPTURE OURS_JSON

CAPTURE is KVH 1750 Format A bytes at 1 kHz with the default settings (delta angles in rad,
accelerations in g); this script decodes it itself with numpy (header FE 81 FF 55, three
big-endian float32 delta angles, three float32 accelerations, status, sequence, temperature,
CRC), turns the float32 values into °/h and m/s² as gyrolat does, and runs allantools.oadev
(data_type="freq") at the τ gyrolat reported. Every τ and axis must agree within max(1 %,
allantools' own error bar); prints one line per τ and the time each took, and exits 1 if not.
"""

import json
import sys
import time

import allantools
import numpy as np

RATE_HZ = 1000.0
DEG_H_PER_RAD_S = 180.0 / np.pi * 3600.0
STANDARD_GRAVITY = 9.80665


def decode(path):
    raw = np.fromfile(path, dtype=np.uint8)
    frame = 36
    n = len(raw) // frame
    frames = raw[: n * frame].reshape(n, frame)
    header = frames[:, :4]
    if not (header == np.array([0xFE, 0x81, 0xFF, 0x55], dtype=np.uint8)).all():
        sys.exit("peer.py: not a clean KVH Format A capture")
    values = frames[:, 4:28].copy().view(">f4").astype(np.float64)
    gyro = values[:, :3] * RATE_HZ * DEG_H_PER_RAD_S
    accel = values[:, 3:6] * STANDARD_GRAVITY
    return gyro, accel


def main():
    capture, ours_path = sys.argv[1], sys.argv[2]
    with open(ours_path) as f:
        ours = json.load(f)
    t0 = time.perf_counter()
    gyro, accel = decode(capture)
    t_decode = time.perf_counter() - t0
    taus = np.array(ours["tau_s"])
    worst = 0.0
    bad = 0
    t_peer = 0.0
    rows = {}
    for name, data, key in (("gyro", gyro, "gyro_adev_deg_h"), ("accel", accel, "accel_adev_m_s2")):
        for axis in range(3):
            t1 = time.perf_counter()
            t2, dev, err, ns = allantools.oadev(data[:, axis], rate=RATE_HZ, data_type="freq", taus=taus)
            t_peer += time.perf_counter() - t1
            for tau, d, e in zip(t2, dev, err):
                i = int(np.argmin(np.abs(taus - tau)))
                mine = ours[key][i][axis]
                rel = abs(mine / d - 1.0)
                allowed = max(0.01, e / d)
                worst = max(worst, rel / allowed)
                ok = rel <= allowed
                bad += not ok
                rows.setdefault(tau, []).append(f"{name} {'xyz'[axis]} {mine:.5e}/{d:.5e} {rel * 100:.3f}%{'' if ok else ' FAIL'}")
    for tau in sorted(rows):
        print(f"tau {tau:10.3f} s: " + "; ".join(rows[tau]))
    print(f"samples {len(gyro)}; allantools oadev on the decoded arrays (6 axes): {t_peer:.2f} s "
          f"(numpy decoding {t_decode:.2f} s); worst |ours/allantools - 1| is {worst:.3f} of the allowed")
    if bad:
        print(f"peer.py: {bad} (tau, axis) pairs disagree")
        sys.exit(1)
    print("peer.py: every tau and axis agrees with allantools")


if __name__ == "__main__":
    main()
