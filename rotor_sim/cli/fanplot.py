"""``rotor_fanplot``: rotating natural frequencies of the baseline blade against rotor speed.

Writes a CSV (Hz and /rev at 100 % speed) and a PNG fan plot with the 1/rev..8/rev rays.
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from ..baseline import baseline_rotor
from ..blas import limit_blas_threads
from ..structure import fan_plot


def main(argv=None):
    limit_blas_threads(1)
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="out/fanplot", help="output folder")
    ap.add_argument("--elements", type=int, default=20)
    a = ap.parse_args(argv)
    rotor = baseline_rotor()
    blade, omega = rotor.blades[0], rotor.rotor_speed_rad_s
    fr = np.linspace(0.2, 1.2, 21)
    fr, hz, kinds = fan_plot(blade, omega, fr, a.elements)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    n_modes = hz.shape[1]
    with open(out / "fanplot.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["speed_fraction"] + [f"mode_{i + 1}_hz" for i in range(n_modes)]
                   + [f"mode_{i + 1}_kind" for i in range(n_modes)])
        for x, row, kr in zip(fr, hz, kinds):
            w.writerow([f"{x:.3f}"] + [f"{v:.4f}" for v in row] + list(kr))
    i100 = int(np.argmin(np.abs(fr - 1.0)))
    per_rev = hz[i100] * 2 * np.pi / omega
    print("Baseline blade at 100 % rotor speed (/rev): "
          + ", ".join(f"{k} {v:.3f}" for k, v in zip(kinds[i100], per_rev)))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 5))
    f0 = omega / (2 * np.pi)
    for n in range(1, 9):
        ax.plot(fr, n * fr * f0, color="0.85", lw=0.8)
        ax.text(fr[-1], n * fr[-1] * f0, f"{n}/rev", fontsize=7, color="0.5")
    colours = {"flap": "tab:blue", "lag": "tab:red", "torsion": "tab:green"}
    for i in range(n_modes):
        ax.plot(fr, hz[:, i], color="0.4", lw=1.0)
        for k, c in colours.items():
            sel = kinds[:, i] == k
            ax.plot(fr[sel], hz[sel, i], "o", ms=4, color=c,
                    label=k if i == 0 or not ax.get_legend_handles_labels()[1].count(k) else None)
    ax.axvline(1.0, color="k", lw=0.5)
    ax.set_xlabel("rotor speed / nominal (nominal 27.05 rad/s)")
    ax.set_ylabel("rotating natural frequency (Hz)")
    ax.set_title("SH-60 baseline blade fan plot (articulated, pitch-link spring)")
    ax.legend(fontsize=8, title="dominant motion")
    fig.tight_layout()
    fig.savefig(out / "fanplot.png", dpi=110)
    print(f"wrote {out / 'fanplot.csv'} and {out / 'fanplot.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
