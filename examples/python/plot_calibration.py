#!/usr/bin/env python3
"""Raw vs calibrated magnetometer field of a log, with the Python module ironcal (docs/python.md).

    PYTHONPATH=build python3 examples/python/plot_calibration.py LOG [-o calibration.png] [--method refined]

Calibrates LOG as `ironcal calibrate LOG` does, applies the calibration to every magnetometer
sample and plots the field before and after: its three components against time, its magnitude
(calibrated: constant, the Earth's field strength in the calibration's units), and the body x-y
plane, where the calibrated field of a level turn is a circle about the origin. Runs headless (matplotlib's Agg backend).
"""
import argparse
import sys

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ironcal  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("log", help="log CSV, PX4 ULog or ArduPilot DataFlash")
    ap.add_argument("-o", "--output", default="calibration.png", help="image to write")
    ap.add_argument("--method", default="refined", help="refined | ekf14 | kf12 | sphere | ellipsoid")
    args = ap.parse_args()

    try:
        log = ironcal.read_log(args.log)
        cal = ironcal.calibrate_log(args.log, method=args.method)
    except ironcal.Error as e:  # the CLI's message and exit status
        print(f"ironcal: {e}", file=sys.stderr)
        return e.exit_code
    for w in cal.warnings:
        print(f"warning: {w}", file=sys.stderr)

    t, raw = log["mag_t"], log["mag"]
    calibrated = cal.apply(raw)
    units = "log units" if log["field_units"] == "log" else log["field_units"]

    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    for i, name in enumerate("xyz"):
        ax[0, 0].plot(t, raw[:, i], lw=0.8, label=f"raw m{name}")
        ax[0, 1].plot(t, calibrated[:, i], lw=0.8, label=f"calibrated m{name}")
    for a, title in ((ax[0, 0], "raw field"), (ax[0, 1], "calibrated field m_b = S·[1, m] (body axes)")):
        a.set_title(title)
        a.set_xlabel("t (s)")
        a.set_ylabel(units)
        a.legend(loc="upper right", fontsize=8)
    ax[1, 0].plot(t, np.linalg.norm(raw, axis=1), lw=0.8, label="|raw|")
    ax[1, 0].plot(t, np.linalg.norm(calibrated, axis=1), lw=0.8, label="|calibrated|")
    ax[1, 0].set_title("field magnitude")
    ax[1, 0].set_xlabel("t (s)")
    ax[1, 0].legend(fontsize=8)
    ax[1, 1].plot(raw[:, 0], raw[:, 1], ".", ms=1, label="raw")
    ax[1, 1].plot(calibrated[:, 0], calibrated[:, 1], ".", ms=1, label="calibrated")
    ax[1, 1].set_aspect("equal", adjustable="datalim")
    ax[1, 1].axhline(0, color="0.7", lw=0.5)
    ax[1, 1].axvline(0, color="0.7", lw=0.5)
    ax[1, 1].set_title("x-y plane")
    ax[1, 1].legend(fontsize=8, markerscale=8)
    pred = cal.predicted_heading_error_deg
    note = f", predicted heading error at 30° tilt {pred[30]:.2f}°" if pred else ""
    fig.suptitle(f"{args.log}: method {cal.method}{note}")
    fig.tight_layout()
    fig.savefig(args.output, dpi=110)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
