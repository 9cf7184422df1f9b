#!/usr/bin/env python3
"""The memo's figures 2 to 4 (D. Bock 2000) for the RPA XY mount, with matplotlib.

Figure 2: the actuator lengths x and y over the sky. Figure 3: sky angle per unit actuator length along each
axis. Figure 4: the actuator speed per unit sky rate, the four partials dx/dA, dx/dE, dy/dA, dy/dE.

    PYTHONPATH=build/release/python python3 examples/python/xy_figures.py --out figures/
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
    parser.add_argument("--out", default=".", help="folder for the PNG files")
    parser.add_argument("--step-deg", type=float, default=1.0, help="grid step [deg]")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)

    mount = dm.rpa_xy_mount()
    az = np.radians(np.arange(0.0, 360.0 + 1e-9, args.step_deg))
    el = np.radians(np.arange(0.0, 90.0 + 1e-9, args.step_deg))
    A, E = np.meshgrid(az, el)
    r = mount.evaluate(A, E)  # the loop over the grid runs in C++; NaN where there is no solution
    extent = [0, 360, 0, 90]

    # Figure 2: lengths over the sky, in inches as the memo gives them.
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5), constrained_layout=True)
    for ax, key, title in zip(axes, ["x", "y"], ["x (lower axis, α)", "y (upper axis, β)"]):
        im = ax.imshow(units.m_to_in(r[key]), origin="lower", extent=extent, aspect="auto", cmap="viridis")
        ax.set(title=f"{title} [in]", xlabel="azimuth [deg]", ylabel="elevation [deg]")
        fig.colorbar(im, ax=ax)
    fig.suptitle(f"{mount.name}: actuator lengths over the sky (memo fig. 2); blank: beyond the triangles")
    fig.savefig(os.path.join(args.out, "xy_fig2_lengths.png"), dpi=110)

    # Figure 3: sky angle per unit length against length, over each triangle's range.
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True)
    for ax, tri in zip(axes, [mount.x_axis, mount.y_axis]):
        a = np.linspace(tri.angle_range.lower, tri.angle_range.upper, 402)[1:-1]
        length = tri.length(a)
        deg_per_in = np.degrees(1.0 / units.m_to_in(tri.rate(a)))
        ax.plot(units.m_to_in(length), deg_per_in, lw=2)
        ax.set(title=f"{tri.name} axis", xlabel="actuator length [in]", ylabel="axis angle per length [deg/in]")
        ax.grid(True)
    fig.suptitle(f"{mount.name}: sky angle per unit actuator length (memo fig. 3)")
    fig.savefig(os.path.join(args.out, "xy_fig3_axis_rates.png"), dpi=110)

    # Figure 4: actuator speed per sky rate [in/deg], clipped at ±1 in/deg (singular at the keyholes).
    fig, axes = plt.subplots(2, 2, figsize=(13, 8), constrained_layout=True)
    for ax, key in zip(axes.flat, ["dx_daz", "dx_del", "dy_daz", "dy_del"]):
        v = np.clip(units.m_to_in(r[key]) * np.pi / 180.0, -1.0, 1.0)
        im = ax.imshow(v, origin="lower", extent=extent, aspect="auto", cmap="RdBu_r", vmin=-1, vmax=1)
        ax.set(title=f"∂{key[1]}/∂{'A' if key.endswith('az') else 'E'} [in/deg]", xlabel="azimuth [deg]",
               ylabel="elevation [deg]")
        fig.colorbar(im, ax=ax)
    fig.suptitle(f"{mount.name}: actuator speed per sky rate (memo fig. 4), clipped at ±1 in/deg")
    fig.savefig(os.path.join(args.out, "xy_fig4_partials.png"), dpi=110)

    zenith = mount.inverse(0.0, np.pi / 2)
    print(f"at the zenith x = {units.m_to_in(zenith.x):.3f} in, y = {units.m_to_in(zenith.y):.3f} in "
          f"(memo: 40.181 in, 21.628 in); wrote xy_fig2_lengths.png, xy_fig3_axis_rates.png, xy_fig4_partials.png "
          f"in {args.out}")


if __name__ == "__main__":
    main()
