#!/usr/bin/env bash
# Installs the Debian 12 packages that dishmotion's build, tests and benchmarks need, and the operator's page's one npm
# package (web/package-lock.json).
# Idempotent: packages already present are left as they are. Run as root (or with sudo available).
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev          # linear algebra
  libcli11-dev           # command line
  libtomlplusplus-dev    # configuration files
  nlohmann-json3-dev     # JSON output
  libfmt-dev             # formatting (GCC 12 has no <format>)
  libgtest-dev libgmock-dev googletest
  libbenchmark-dev       # Google Benchmark
  libgsl-dev             # reference root finder for the forward-kinematics benchmark
  liberfa-dev            # astronomy: ICRS to observed az/el (IAU SOFA algorithms)
  libboost-dev           # the service's HTTP and WebSocket API (Boost.Beast, Boost.Asio; header-only)
  libsqlite3-dev         # the service's record (SQLite, WAL)
  libmodbus-dev          # the Medicina MSCU's Modbus TCP server (docs/protocols.md)
  libhamlib-utils        # tests: rotctl and rotctld, Hamlib's clients and reference server
  python3-pymodbus python3-serial-asyncio  # tests: the DISCOS-like Modbus client (pymodbus imports serial_asyncio)
  mbpoll                 # tests: a Modbus command-line client
  libindi-dev libnova-dev  # the INDI driver indi_dishmotion (libindidriver, INDI's libnova conversions)
  indi-bin               # tests: indiserver, indi_setprop, indi_getprop, indi_eval
  chromium chromium-driver python3-selenium  # tests: the operator's page in a real (headless) browser
  libtango-dev           # the Tango device server DishmotionDS (docs/tango.md; Tango 9.3, omniORB, ZeroMQ)
  python3-tango          # tests and examples: PyTango, the Tango clients' Python binding
  mariadb-server tango-db tango-starter tango-accesscontrol  # a real Tango system: MySQL, DataBaseds, Starter, access control (scripts/tango-array.py runs its own)
  linuxcnc-uspace linuxcnc-uspace-dev  # the drives through LinuxCNC's HAL (hal.h, liblinuxcnchal, halcmd; docs/hardware.md)
  gnuplot-nox            # figures (xy figures)
  fonts-dejavu-core      # the font the figures use
  clang-format
  clang libclang-rt-14-dev            # libFuzzer, ASan and UBSan for the parsers' fuzz targets (fuzz/)
  python3 python3-dev pybind11-dev   # the Python module
  python3-numpy python3-pytest python3-matplotlib  # its arrays, tests and examples
)

# npm (for the operator's page's one dependency, below): Debian's, unless the machine has a Node.js with its
# own npm already.
command -v npm > /dev/null || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if ((${#missing[@]} == 0)); then
  echo "setup: all ${#packages[@]} packages already installed"
else
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  echo "setup: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  # tango-db would configure a system-wide database through dbconfig-common (a running MariaDB, a password):
  # not wanted, the tests and the demo run their own (scripts/tango-array.py). And no package's service is
  # started by the install (MariaDB's, DataBaseds's, the Starter's): a policy-rc.d for its duration, unless
  # the machine has one of its own.
  echo "tango-db tango-db/dbconfig-install boolean false" | $SUDO debconf-set-selections
  policy=""
  if [ ! -e /usr/sbin/policy-rc.d ]; then
    policy=/usr/sbin/policy-rc.d
    printf '#!/bin/sh\n# scripts/setup.sh: no service started while it installs\nexit 101\n' | $SUDO tee $policy > /dev/null
    $SUDO chmod 755 $policy
    trap '$SUDO rm -f "$policy"' EXIT
  fi
  $SUDO apt-get update -q
  $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
  if [ -n "$policy" ]; then $SUDO rm -f "$policy"; trap - EXIT; fi
fi

# The operator's page's plots: uPlot from the npm registry, the version and its checksum pinned by
# web/package-lock.json (npm ci verifies the integrity hash); dishmotiond embeds it at build time.
cd "$(dirname "$0")/.."
npm ci --prefix web --no-audit --no-fund --loglevel=error
echo "setup: web/node_modules: uPlot $(sed -n 's/.*"version": "\(.*\)".*/\1/p' web/node_modules/uplot/package.json)"
