#!/usr/bin/env python3
"""The vertex-room feed table of the Medicina subreflector (report tables 1 and 2), printed and plotted.

For feeds every 10° on the 4° circle about the primary focus: the actuator readings of the report's method
(superposition of the θx and θy rotations, table 2) and of the exact rigid rotation, and their difference.

    PYTHONPATH=build/release/python python3 examples/python/feed_table.py --out figures/
"""

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import dishmotion as dm  # noqa: E402
from dishmotion import units  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=".", help="folder for the PNG file")
    parser.add_argument("--theta-deg", type=float, default=4.0, help="angular radius of the feed circle [deg]")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)

    s = dm.medicina_subreflector()
    table = dm.feed_table(s, theta=units.deg_to_rad(args.theta_deg))
    report = units.m_to_mm(table.readings("combined"))
    exact = units.m_to_mm(table.readings("exact"))
    phi = np.degrees(table.phi)
    names = s.actuator_names
    print("phi[deg]  " + "  ".join(f"{n + '[mm]':>10}" for n in names) + "   max|exact-report|[mm]")
    for i in range(len(table)):
        print(f"{phi[i]:8.1f}  " + "  ".join(f"{v:10.3f}" for v in report[i]) +
              f"   {np.abs(exact[i] - report[i]).max():10.4f}")
    print(f"largest difference of the exact method: {units.m_to_mm(table.max_exact_difference):.4f} mm")

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5), constrained_layout=True)
    for k, n in enumerate(names):
        axes[0].plot(phi, report[:, k], lw=2, label=n)
        axes[1].plot(phi, exact[:, k] - report[:, k], lw=2, label=n)
    axes[0].set(title="readings, the report's method (table 2)", xlabel="feed polar angle φ [deg]",
                ylabel="reading [mm]")
    axes[1].set(title="exact rigid rotation − report's method", xlabel="feed polar angle φ [deg]",
                ylabel="difference [mm]")
    for ax in axes:
        ax.grid(True)
        ax.legend()
    fig.suptitle(f"{s.name}: feeds on the {args.theta_deg:g}° circle about the primary focus")
    fig.savefig(os.path.join(args.out, "feed_table.png"), dpi=110)


if __name__ == "__main__":
    main()
