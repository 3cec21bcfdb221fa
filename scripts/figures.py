#!/usr/bin/python3
"""Render the paper's figures from the CSVs of `ironcal reproduce`.

Usage: /usr/bin/python3 scripts/figures.py IN_DIR OUT_DIR

IN_DIR is the directory given to `ironcal reproduce --out` (for instance out/reproduce); OUT_DIR
receives fig2_attitude.png, fig3_coefficients.png, fig4_heading_inclination.png,
fig5_axis_up_kf12.png, fig6_axis_up_ekf14.png and fig8_10_heading_error.png.
Needs only matplotlib and numpy (Debian's python3-matplotlib, python3-numpy).
"""

import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 110
TRUE_HEADING0_DEG = 0.0  # the paper's (and the simulator's) true initial heading
TRUE_INCLINATION_DEG = 56.8  # the paper's site
COEFFS = ["s%d%d" % (i, j) for i in (1, 2, 3) for j in (1, 2, 3, 4)]
HISTORY_KEYS = ["kf12_case1", "kf12_case2", "ekf14_case1", "ekf14_case2", "ekf14_case3"]
ALL_KEYS = HISTORY_KEYS + ["refined_case3"]
LABELS = {
    "before": "before compensation",
    "kf12_case1": "12-state KF, case 1",
    "kf12_case2": "12-state KF, case 2",
    "ekf14_case1": "14-state EKF, case 1",
    "ekf14_case2": "14-state EKF, case 2",
    "ekf14_case3": "14-state EKF, case 3",
    "refined_case3": "refined (ironcal default), case 3",
}
COLORS = {
    "before": "0.35",
    "kf12_case1": "tab:blue",
    "kf12_case2": "tab:orange",
    "ekf14_case1": "tab:green",
    "ekf14_case2": "tab:purple",
    "ekf14_case3": "tab:red",
    "refined_case3": "black",
}
AXIS_COLORS = {"x": "tab:red", "y": "tab:green", "z": "tab:blue"}
UV = {"x": "yz", "y": "zx", "z": "xy"}  # the body components (u, v) plotted for each up axis


class InputProblem(Exception):
    pass


def required_files():
    files = {"attitude.csv": ["t", "roll_deg", "pitch_deg", "heading_deg"]}
    for k in HISTORY_KEYS:
        files["history_%s.csv" % k] = ["t"] + COEFFS + ["heading0_deg", "inclination_deg"]
    for k in ["before"] + ALL_KEYS:
        files["axis_up_%s.csv" % k] = ["up_axis", "u", "v"]
        files["heading_%s.csv" % k] = ["tilt_deg", "point", "heading_deg", "error_deg"]
    return files


def read_csv(path, columns):
    """Columns of a CSV with a header line; numeric columns as float arrays, up_axis as strings."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise InputProblem("%s: empty file" % path)
    header = [h.strip() for h in rows[0]]
    missing = [c for c in columns if c not in header]
    if missing:
        raise InputProblem("%s: missing column(s) %s (header: %s)" % (path, ", ".join(missing), ",".join(header)))
    body = [r for r in rows[1:] if r]
    if not body:
        raise InputProblem("%s: no data rows" % path)
    out = {}
    for c in columns:
        i = header.index(c)
        try:
            vals = [r[i].strip() for r in body]
        except IndexError:
            raise InputProblem("%s: a row has fewer fields than the header" % path)
        if c == "up_axis":
            out[c] = np.array(vals)
        else:
            try:
                out[c] = np.array([float(v) for v in vals])
            except ValueError as e:
                raise InputProblem("%s: column %s: %s" % (path, c, e))
    return out


def load_all(in_dir):
    if not os.path.isdir(in_dir):
        raise InputProblem("%s: not a directory (run `ironcal reproduce --out %s` first)" % (in_dir, in_dir))
    files = required_files()
    absent = [name for name in files if not os.path.isfile(os.path.join(in_dir, name))]
    if absent:
        raise InputProblem("%s lacks %d file(s) written by `ironcal reproduce --out`: %s"
                           % (in_dir, len(absent), ", ".join(absent)))
    return {name: read_csv(os.path.join(in_dir, name), cols) for name, cols in files.items()}


def phases(att):
    """Times of the procedure's phase changes, from the attitude: end of the static period, start and
    end of the tilt (the simulator keeps roll/pitch at zero during the first turn)."""
    t, pitch, roll, head = att["t"], att["pitch_deg"], att["roll_deg"], att["heading_deg"]
    tilt = np.hypot(pitch, roll)
    moving = np.nonzero(np.abs(head) > 0.05)[0]
    t_turn = t[moving[0]] if len(moving) else None
    tilted = np.nonzero(tilt > 0.2)[0]
    t_tilt0 = t[tilted[0]] if len(tilted) else None
    t_tilt1 = None
    if len(tilted):
        full = np.nonzero(tilt > tilt.max() - 0.2)[0]
        t_tilt1 = t[full[0]]
    return [x for x in (t_turn, t_tilt0, t_tilt1) if x is not None]


def mark_phases(ax, marks):
    for x in marks:
        ax.axvline(x, color="0.6", lw=0.7, ls=":")


def save(fig, out_dir, name):
    path = os.path.join(out_dir, name)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    print("wrote", path)


def fig2(data, out_dir):
    a = data["attitude.csv"]
    t = a["t"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.4), sharex=True)
    axes[0].plot(t, a["roll_deg"], color="tab:blue")
    axes[0].set_ylabel("roll (deg)")
    axes[1].plot(t, a["pitch_deg"], color="tab:orange")
    axes[1].set_ylabel("pitch (deg)")
    h = np.mod(a["heading_deg"], 360.0)
    h_plot = h.copy()
    h_plot[1:][np.abs(np.diff(h)) > 180] = np.nan  # break the line at the 360 -> 0 wrap
    axes[2].plot(t, h_plot, color="tab:green")
    axes[2].set_ylabel("heading (deg)")
    axes[2].set_yticks([0, 90, 180, 270, 360])
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        mark_phases(ax, phases(a))
    for ax in axes[:2]:
        lo, hi = ax.get_ylim()
        if hi - lo < 10:
            ax.set_ylim(min(lo, -5), max(hi, 5))
    fig.suptitle("Fig. 2 (simulated): roll, pitch and heading during the calibration procedure\n"
                 "static, level turn, tilt, second turn (dotted: phase changes)", fontsize=10)
    fig.tight_layout()
    save(fig, out_dir, "fig2_attitude.png")


def fig3(data, out_dir):
    hist = data["history_ekf14_case3.csv"]
    marks = phases(data["attitude.csv"])
    t = hist["t"]
    fig, axes = plt.subplots(3, 4, figsize=(11, 7), sharex=True)
    for n, name in enumerate(COEFFS):
        ax = axes[n // 4][n % 4]
        ax.plot(t, hist[name], color="tab:red", lw=1.1)
        ax.axhline(hist[name][-1], color="0.5", lw=0.6, ls="--")
        mark_phases(ax, marks)
        ax.set_title("$s_{%s}$%s   final %.3f" % (name[1:], " (offset)" if name.endswith("1") else "", hist[name][-1]),
                     fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
        if n // 4 == 2:
            ax.set_xlabel("time (s)", fontsize=9)
    fig.suptitle("Fig. 3 (simulated, seed 1): the 12 coefficients of S estimated by the 14-state EKF, case 3 "
                 "($\\psi_0$ = 10°, $\\theta$ = 51.8°)\ndotted: start of the turn, start and end of the tilt; "
                 "dashed: final value", fontsize=10)
    fig.tight_layout()
    save(fig, out_dir, "fig3_coefficients.png")


def fig4(data, out_dir):
    marks = phases(data["attitude.csv"])
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True)
    for k, ls in (("ekf14_case1", "-"), ("ekf14_case2", "-"), ("ekf14_case3", "-")):
        h = data["history_%s.csv" % k]
        lab = LABELS[k]
        axes[0].plot(h["t"], h["heading0_deg"], ls, color=COLORS[k], lw=1.2,
                     label="%s (final %.2f°)" % (lab, h["heading0_deg"][-1]))
        axes[1].plot(h["t"], h["inclination_deg"], ls, color=COLORS[k], lw=1.2,
                     label="%s (final %.2f°)" % (lab, h["inclination_deg"][-1]))
    axes[0].axhline(TRUE_HEADING0_DEG, color="k", ls="--", lw=0.9, label="truth 0°")
    axes[1].axhline(TRUE_INCLINATION_DEG, color="k", ls="--", lw=0.9, label="truth 56.8°")
    axes[0].set_ylabel("initial heading $\\psi_0$ (deg)")
    axes[1].set_ylabel("inclination $\\theta$ (deg)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        mark_phases(ax, marks)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.suptitle("Fig. 4 (simulated, seed 1): initial heading and inclination estimated by the 14-state EKF\n"
                 "guesses: case 1 (0°, 56.8°), case 2 (3°, 55.8°), case 3 (10°, 51.8°)", fontsize=10)
    fig.tight_layout()
    save(fig, out_dir, "fig4_heading_inclination.png")


def conic_ratio(u, v):
    """Minor/major axis ratio of the conic a u² + b uv + c v² + d u + e v = 1 fitted by least squares
    (the same quantity as axis_up_ratio in reproduce.json, here for the one seed in the CSV)."""
    A = np.column_stack([u * u, u * v, v * v, u, v])
    k = np.linalg.lstsq(A, np.ones_like(u), rcond=None)[0]
    ev = np.abs(np.linalg.eigvalsh(np.array([[k[0], k[1] / 2], [k[1] / 2, k[2]]])))
    return float(np.sqrt(ev.min() / ev.max()))


def axis_up_panel(ax, d, title):
    for a in "xyz":
        m = d["up_axis"] == a
        if not m.any():
            raise InputProblem("axis_up CSV for '%s' has no rows with up_axis=%s" % (title, a))
        u, v = d["u"][m], d["v"][m]
        uu, vv = np.append(u, u[0]), np.append(v, v[0])  # close the curve
        ax.plot(uu, vv, "-", color=AXIS_COLORS[a], lw=1.2,
                label="%s up: (%s, %s), ratio %.3f" % (a, UV[a][0], UV[a][1], conic_ratio(u, v)))
        ax.plot(u, v, ".", color=AXIS_COLORS[a], ms=3)
    ax.axhline(0, color="0.7", lw=0.6)
    ax.axvline(0, color="0.7", lw=0.6)
    ax.plot([0], [0], "k+", ms=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("u (gauss)", fontsize=8)
    ax.set_ylabel("v (gauss)", fontsize=8)
    ax.tick_params(labelsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.8)


def fig_axis_up(data, out_dir, keys, name, title):
    fig, axes = plt.subplots(1, len(keys), figsize=(4.3 * len(keys), 4.6))
    for ax, k in zip(axes, keys):
        axis_up_panel(ax, data["axis_up_%s.csv" % k], LABELS[k])
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save(fig, out_dir, name)


def fig8_10(data, out_dir):
    rows = [("before",), ("kf12_case1", "kf12_case2"), ("ekf14_case1", "ekf14_case2", "ekf14_case3", "refined_case3")]
    row_titles = ["before compensation", "12-state KF", "14-state EKF and refined"]
    tilts = [0, 30, 60]
    fig, axes = plt.subplots(3, 3, figsize=(12, 9), sharex=True)
    for r, keys in enumerate(rows):
        for c, tilt in enumerate(tilts):
            ax = axes[r][c]
            for k in keys:
                d = data["heading_%s.csv" % k]
                m = np.abs(d["tilt_deg"] - tilt) < 0.5
                if not m.any():
                    raise InputProblem("heading_%s.csv: no rows at tilt %d deg" % (k, tilt))
                hd, err = d["heading_deg"][m], d["error_deg"][m]
                o = np.argsort(hd)
                std = np.std(err)
                ax.plot(hd[o], err[o], "o-", color=COLORS[k], ms=3.5, lw=1.1,
                        label="%s: max %.2f, std %.2f" % (LABELS[k], np.max(np.abs(err)), std))
            ax.axhline(0, color="0.6", lw=0.6)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=8)
            ax.set_xticks(range(0, 361, 60))
            lo, hi = ax.get_ylim()
            ax.set_ylim(lo, hi + (hi - lo) * (0.12 + 0.13 * len(keys)))  # headroom for the legend
            ax.legend(fontsize=7, loc="upper left", framealpha=0.9)
            if r == 0:
                ax.set_title("tilt %d° (Fig. %d)" % (tilt, 8 + c), fontsize=10)
            if c == 0:
                ax.set_ylabel("%s\nheading error (deg)" % row_titles[r], fontsize=9)
            if r == 2:
                ax.set_xlabel("heading (deg)", fontsize=9)
    fig.suptitle("Figs. 8–10 (simulated, seed 1): heading error over one turn, 12 points, at tilts 0/30/60°; "
                 "note the different y scales per row", fontsize=10)
    fig.tight_layout()
    save(fig, out_dir, "fig8_10_heading_error.png")


def main(argv):
    if len(argv) != 3:
        sys.stderr.write("usage: %s IN_DIR OUT_DIR\n" % argv[0])
        return 2
    in_dir, out_dir = argv[1], argv[2]
    try:
        data = load_all(in_dir)
        os.makedirs(out_dir, exist_ok=True)
        fig2(data, out_dir)
        fig3(data, out_dir)
        fig4(data, out_dir)
        fig_axis_up(data, out_dir, ["before", "kf12_case1", "kf12_case2"], "fig5_axis_up_kf12.png",
                    "Fig. 5 (simulated, seed 1): horizontal field components while turning with x, y, z up, "
                    "12-state KF\n(ratio = minor/major axis of a fitted conic, 1 = circle; + = origin)")
        fig_axis_up(data, out_dir, ["before", "ekf14_case3", "refined_case3"], "fig6_axis_up_ekf14.png",
                    "Fig. 6 (simulated, seed 1): horizontal field components while turning with x, y, z up, "
                    "14-state EKF and refined, case 3\n(ratio = minor/major axis of a fitted conic, 1 = circle; "
                    "+ = origin)")
        fig8_10(data, out_dir)
    except InputProblem as e:
        sys.stderr.write("figures.py: error: %s\n" % e)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
