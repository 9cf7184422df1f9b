#!/usr/bin/env python3
"""A drive report for one actuator: the ten checks of the report (ch. 2), and its cycle and temperature.

    PYTHONPATH=build/release/python python3 examples/python/drive_report.py --actuator Z1 --out figures/
"""

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dishmotion import drives, units  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--actuator", default="Z1")
    parser.add_argument("--ambient-c", type=float, default=20.0, help="ambient (oil) temperature [°C]")
    parser.add_argument("--out", default=".", help="folder for the PNG file")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)

    d = drives.medicina_drives()[args.actuator]
    ambient = units.celsius_to_kelvin(args.ambient_c)
    report = drives.verify(d.actuator, d.cycle, ambient)
    print(report)

    p = drives.cycle_profile(d.actuator, d.cycle, ambient, 0.005, 4 * d.actuator.motor.thermal_time_constant)
    m = d.actuator.motor
    fig, axes = plt.subplots(2, 2, figsize=(13, 8), constrained_layout=True)
    axes[0, 0].plot(p["time"], p["motor_speed"] * 60 / (2 * 3.141592653589793))
    axes[0, 0].set(title="motor speed", xlabel="time [s]", ylabel="[rpm]")
    axes[0, 1].plot(p["time"], p["torque"])
    for v, c in [(m.continuous_torque, "gray"), (m.peak_torque, "red")]:
        axes[0, 1].axhline(v, ls="--", color=c)
        axes[0, 1].axhline(-v, ls="--", color=c)
    axes[0, 1].set(title="motor torque (dashed: continuous, peak)", xlabel="time [s]", ylabel="[N·m]")
    axes[1, 0].plot(p["time"], p["current"])
    axes[1, 0].set(title="motor current", xlabel="time [s]", ylabel="[A]")
    axes[1, 1].plot(p["thermal_time"] / 60, units.kelvin_to_celsius(p["thermal_temperature"]))
    axes[1, 1].set(title="winding temperature from cold", xlabel="time [min]", ylabel="[°C]")
    for ax in axes.flat:
        ax.grid(True)
    fig.suptitle(f"{args.actuator} ({m.name}, {report.duty}) at {args.ambient_c:g} °C: "
                 + ("all ten checks pass" if report.passed else f"fails {report.first_failure}"))
    fig.savefig(os.path.join(args.out, f"drive_{args.actuator}.png"), dpi=110)


if __name__ == "__main__":
    main()
