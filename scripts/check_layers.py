#!/usr/bin/env python3
"""Fails on an #include that goes up the layer order of dishmotion.

The order is written here and nowhere else (docs/architecture.md points to it). A module may include its own
headers and those of any module in a lower layer; modules of one layer (subreflector, xy, sky) may include
each other. Parsers depend on the model, never the reverse; the service's core (its control loop, command layer,
drives and record) sits above the presets, and the fronts (cli, python, daemon) on top: nothing in the library
includes them.

Usage: check_layers.py [ROOT]   (ROOT: the source tree, default: this script's parent folder)
Exit 0 when every include goes down or sideways within a layer, 1 with one line per offending include.
"""

import pathlib
import re
import sys

# Lowest first. Each entry: the modules of one layer.
LAYERS = [
    ("core",),
    ("subreflector", "xy", "sky"),  # kinematics
    ("motion",),
    ("drives",),
    ("operations",),
    ("config",),  # parsers only
    ("presets",),
    ("service",),  # the positioner service's library part, built on presets and operations
    ("hal",),  # the drives through LinuxCNC's HAL, a back-end of the service's Hardware
    ("cli", "python", "daemon"),  # fronts
]

RANK = {m: i for i, layer in enumerate(LAYERS) for m in layer}
INCLUDE = re.compile(r'^\s*#\s*include\s*"dishmotion/([A-Za-z_]+)(/|\.hpp")')


def module_of(path: pathlib.Path, root: pathlib.Path):
    """The module a source file belongs to, or None for files outside the layered tree (tests, benches)."""
    parts = path.relative_to(root).parts
    if parts[:2] == ("include", "dishmotion") and len(parts) >= 3:
        return parts[2].removesuffix(".hpp") if len(parts) == 3 else parts[2]
    if parts[0] == "src" and len(parts) >= 3:
        return parts[1]
    if parts[0] == "cli":
        return "cli"
    if parts[:2] == ("python", "src"):
        return "python"
    if parts[0] in ("service", "daemon") and len(parts) >= 2:
        return parts[0] if parts[0] == "daemon" else "service"
    return None


def check(root: pathlib.Path):
    problems = []
    for path in sorted(root.rglob("*")):
        if path.suffix not in (".hpp", ".cpp", ".h") or "build" in path.relative_to(root).parts:
            continue
        mod = module_of(path, root)
        if mod is None:
            continue
        if mod not in RANK:
            problems.append(f"{path.relative_to(root)}: module '{mod}' is not in the layer order of {__file__}")
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            m = INCLUDE.match(line)
            if not m:
                continue
            dep = m.group(1)
            if dep == "version":  # generated, of no layer
                continue
            if dep not in RANK:
                problems.append(f"{path.relative_to(root)}:{n}: includes unknown module '{dep}'")
            elif RANK[dep] > RANK[mod]:
                problems.append(
                    f"{path.relative_to(root)}:{n}: {mod} (layer {RANK[mod]}) includes {dep} "
                    f"(layer {RANK[dep]}), which is above it")
    return problems


def main(argv):
    root = pathlib.Path(argv[1] if len(argv) > 1 else pathlib.Path(__file__).resolve().parent.parent).resolve()
    problems = check(root)
    for p in problems:
        print(p)
    if problems:
        print(f"layers: {len(problems)} include(s) against the order")
        return 1
    print("layers: every include goes down the order")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
