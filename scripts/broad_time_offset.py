#!/usr/bin/env python3
"""The magnetometer's time offset on BROAD trials (docs/accuracy.md, "Magnetometer time offset").

For each trial: the lag of the factory-calibrated magnetometer against the optical truth (the shift
of its stamps that minimises the heading RMS, `ironcal evaluate` of an identity calibration with
that "magnetometer_time_offset_s"), the gyro's lag against the optical angular rate, and the
default calibration of the trial with tests/test_broad.cpp's distortion injected, with and
without the time offset (and with any extra calibrate flags given).

With --cross: the calibration of each distorted trial applied to every other distorted trial
(issue 26's cross-trial test), heading RMS against the optical truth divided by the factory
calibration's on that trial as logged.

usage: scripts/broad_time_offset.py IRONCAL TRIAL.csv... [--flags=--no-gyro-bias] [--cross]
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile


def rotation(axis, angle_deg):
    n = math.sqrt(sum(a * a for a in axis))
    x, y, z = (a / n for a in axis)
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    C = 1 - c
    return [[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C]]


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


# tests/test_broad.cpp inject_distortion: k = R(4° about (0.3, −0.5, 0.8)) · sym, b = (25, −18, 12) µT.
K = matmul(rotation((0.3, -0.5, 0.8), 4.0), [[1.10, 0.04, -0.03], [0.04, 0.92, 0.05], [-0.03, 0.05, 1.06]])
B = (25.0, -18.0, 12.0)


def distorted_copy(src, dst):
    with open(src) as f, open(dst, "w", newline="") as g:
        r, w = csv.reader(f), csv.writer(g)
        head = next(r)
        w.writerow(head)
        im = [head.index(c) for c in ("mx", "my", "mz")]
        for row in r:
            if row[im[0]] != "":
                m = [float(row[i]) for i in im]
                for a in range(3):
                    row[im[a]] = "%.6f" % (sum(K[a][k] * m[k] for k in range(3)) + B[a])
            w.writerow(row)


def run(args):
    p = subprocess.run(args, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit("%s: %s" % (" ".join(args), p.stderr.strip()))
    return p.stdout


def evaluate_rms(ironcal, cal_json, log, tmp):
    path = os.path.join(tmp, "cal.json")
    with open(path, "w") as f:
        json.dump(cal_json, f)
    return json.loads(run([ironcal, "evaluate", "--json", path, log]))["rms_deg"]


def identity(offset_s):
    return {"format": "ironcal.calibration.v1", "method": "factory",
            "S": [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "magnetometer_time_offset_s": offset_s}


def lag_scan(ironcal, log, tmp):
    """The stamp shift (s) minimising the factory heading RMS: 1 ms grid, then a parabola."""
    rms = {ms: evaluate_rms(ironcal, identity(ms / 1000), log, tmp) for ms in range(-10, 41, 2)}
    best = min(rms, key=rms.get)
    fine = {ms: evaluate_rms(ironcal, identity(ms / 1000), log, tmp) for ms in range(best - 2, best + 3)}
    best = min(fine, key=fine.get)
    a, b, c = fine.get(best - 1), fine[best], fine.get(best + 1)
    shift = best + (0.5 * (a - c) / (a - 2 * b + c) if a is not None and c is not None and a - 2 * b + c > 0 else 0)
    return shift / 1000, fine[best], rms[0]


def gyro_lag(log):
    """The shift (s) of the gyro stamps that best matches the optical body rate (least squares)."""
    t, g, q = [], [], []
    with open(log) as f:
        r = csv.DictReader(f)
        for row in r:
            if "" in (row[c] for c in ("gx", "gy", "gz", "gt_qw", "gt_qx", "gt_qy", "gt_qz")):
                continue  # optical dropout
            t.append(float(row["t"]))
            g.append([float(row[c]) for c in ("gx", "gy", "gz")])
            q.append([float(row[c]) for c in ("gt_qw", "gt_qx", "gt_qy", "gt_qz")])

    def qmul(a, b):
        return [a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]]

    opt = []  # body rate from q_{i-1}⁻¹·q_{i+1}
    for i in range(1, len(t) - 1):
        a = q[i - 1]
        d = qmul([a[0], -a[1], -a[2], -a[3]], q[i + 1])
        s = 1 if d[0] >= 0 else -1
        dt = t[i + 1] - t[i - 1]
        if dt > 0.02:
            continue  # across a dropout
        opt.append((t[i], [2 * s * d[k] / dt for k in (1, 2, 3)]))

    def cost(shift):
        j, total = 0, 0.0
        for ti, w in opt:
            tg = ti + shift  # the gyro sample stamped ti + shift measured the rate at ti
            while j + 1 < len(t) and t[j + 1] < tg:
                j += 1
            if j + 1 >= len(t) or t[j] > tg:
                continue
            u = (tg - t[j]) / (t[j + 1] - t[j])
            total += sum(((1 - u) * g[j][k] + u * g[j + 1][k] - w[k]) ** 2 for k in range(3))
        return total

    costs = {ms: cost(ms / 1000) for ms in range(-10, 21, 1)}
    best = min(costs, key=costs.get)
    a, b, c = costs.get(best - 1), costs[best], costs.get(best + 1)
    frac = 0.5 * (a - c) / (a - 2 * b + c) if a is not None and c is not None and a - 2 * b + c > 0 else 0
    return (best + frac) / 1000


def calibrate(ironcal, log, flags, tmp, name):
    path = os.path.join(tmp, name)
    run([ironcal, "calibrate", log, "-o", path] + flags)
    with open(path) as f:
        cal = json.load(f)
    return path, cal


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ironcal")
    ap.add_argument("trials", nargs="+")
    ap.add_argument("--flags", default="", help="extra calibrate flags for both calibrations")
    ap.add_argument("--cross", action="store_true", help="only the cross-trial table")
    a = ap.parse_args()
    flags = a.flags.split()
    with tempfile.TemporaryDirectory() as tmp:
        if a.cross:
            return cross(a.ironcal, a.trials, flags, tmp)
        for trial in a.trials:
            name = os.path.basename(trial)[:2]
            lag, factory_shifted, factory = lag_scan(a.ironcal, trial, tmp)
            glag = gyro_lag(trial)
            dist = os.path.join(tmp, "distorted.csv")
            distorted_copy(trial, dist)
            print("trial %s: magnetometer lag to the optical truth %.1f ms (factory heading RMS %.2f° as stamped, "
                  "%.2f° shifted), gyro lag %.1f ms, magnetometer − gyro %.1f ms"
                  % (name, 1000 * lag, factory, factory_shifted, 1000 * glag, 1000 * (lag - glag)))
            for label, extra in (("with offset", []), ("no offset", ["--no-time-offset"])):
                path, cal = calibrate(a.ironcal, dist, flags + extra, tmp, "c.json")
                rms = json.loads(run([a.ironcal, "evaluate", "--json", path, dist]))["rms_deg"]
                u = cal.get("uncertainty_1sigma", {})
                tau, tau_s = cal.get("magnetometer_time_offset_s"), u.get("magnetometer_time_offset_s")
                gb = cal.get("gyro_bias_rad_s")
                print("  %-11s offset %s, inclination %.1f° ± %.1f, gyro bias %s rad/s, heading RMS %.2f° (%.2f× factory)"
                      % (label, "%.1f ± %.1f ms" % (1000 * tau, 1000 * tau_s) if tau is not None else "-",
                         cal["inclination_deg"], u.get("inclination_deg", float("nan")),
                         "[%.5f %.5f %.5f]" % tuple(gb) if gb else "-", rms, rms / factory))


def cross(ironcal, trials, flags, tmp):
    names = [os.path.basename(t)[:2] for t in trials]
    factory, dist = {}, {}
    for n, t in zip(names, trials):
        factory[n] = evaluate_rms(ironcal, identity(0.0), t, tmp)
        dist[n] = os.path.join(tmp, n + ".csv")
        distorted_copy(t, dist[n])
    for label, extra in (("with offset", []), ("no offset", ["--no-time-offset"])):
        ratios = []
        for a in names:
            path, cal = calibrate(ironcal, dist[a], flags + extra, tmp, a + ".json")
            for b in names:
                if a == b:
                    continue
                rms = json.loads(run([ironcal, "evaluate", "--json", path, dist[b]]))["rms_deg"]
                ratios.append(rms / factory[b])
                print("%s: calibration of %s on %s: heading RMS %.2f° (%.2f× factory %.2f°)"
                      % (label, a, b, rms, rms / factory[b], factory[b]))
        ratios.sort()
        n = len(ratios)
        median = ratios[n // 2] if n % 2 else 0.5 * (ratios[n // 2 - 1] + ratios[n // 2])
        print("%s: median %.2f×, worst %.2f× over %d pairs" % (label, median, ratios[-1], n))


if __name__ == "__main__":
    main()
