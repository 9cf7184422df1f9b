#!/usr/bin/env bash
# A LinuxCNC HAL session in the foreground (docs/hardware.md), the way this machine needs it:
#   scripts/hal-sim.sh HALFILE        loads HALFILE (for example packaging/hal/sim-medicina.hal), prints
#                                     "HAL ready" once its components are loaded and its threads run, and on
#                                     SIGTERM or Ctrl-C unloads everything and exits 0;
#   scripts/hal-sim.sh halcmd ARGS…   runs halcmd against that session (for people and for tests).
# HAL's rtapi_app (setuid root) refuses to run as root without a fallback user: as root, RTAPI_UID is set to
# nobody's uid (or keep yours), and RTAPI_FIFO_PATH to a directory both may use. One HAL per machine: its
# shared memory has a fixed key, so a second session is refused.
set -euo pipefail
if [ "$(id -u)" = 0 ]; then export RTAPI_UID=${RTAPI_UID:-$(id -u nobody)}; fi
fifo_dir=${DISHMOTION_HAL_DIR:-/tmp/dishmotion-hal-$(id -u)}
mkdir -p "$fifo_dir"
chmod 1777 "$fifo_dir"
export RTAPI_FIFO_PATH=${RTAPI_FIFO_PATH:-$fifo_dir/rtapi_fifo}

if [ "${1:-}" = halcmd ]; then
  shift
  exec halcmd "$@"
fi
if [ $# -ne 1 ] || [ ! -f "$1" ]; then
  echo "usage: scripts/hal-sim.sh HALFILE | scripts/hal-sim.sh halcmd ARGS..." >&2
  exit 2
fi
# HAL's shared memory (key "HAL2", 0x48414c32) exists while a session runs.
if ipcs -m | grep -qi '0x48414c32'; then
  echo "hal-sim.sh: a HAL session is running already (end it: its hal-sim.sh's Ctrl-C, or halrun -U)" >&2
  exit 1
fi
stop() {
  trap - TERM INT
  halcmd stop >/dev/null 2>&1 || true
  halcmd unload all >/dev/null 2>&1 || true
  timeout 20 halrun -U >/dev/null 2>&1 || true
}
sleeper=
trap '[ -n "$sleeper" ] && kill "$sleeper" 2>/dev/null; stop; exit 0' TERM INT
if ! timeout 60 halcmd -f "$1"; then
  echo "hal-sim.sh: $1 did not load" >&2
  stop
  exit 1
fi
# The simulated plants' e-stop latch starts open: a rising edge on estop-reset closes it.
if halcmd show sig estop-reset 2>/dev/null | grep -q 'estop-reset'; then
  halcmd sets estop-reset TRUE && sleep 0.05 && halcmd sets estop-reset FALSE
fi
echo "HAL ready"
sleep infinity &
sleeper=$!
wait "$sleeper" || true
stop
