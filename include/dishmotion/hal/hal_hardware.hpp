#pragma once
/// @file
/// The drives through LinuxCNC's HAL (docs/hardware.md): dishmotiond as a userspace HAL component whose loop
/// reads and writes HAL pins (shared memory: no system call, no allocation, no lock in a period). HAL does
/// the I/O (hostmot2, EtherCAT, parallel port), the position loops (pid, or the drive in CSP mode), the
/// watchdog and the e-stop chain; dishmotion sends position set points with velocity feed-forward at its loop
/// rate.
///
/// Pins (`<c>` the component's name, `<axis>` the positioner's axis names; mm, mm/s, A, °C at this edge), named
/// as LinuxCNC's joints:
///   per axis, out: `<c>.<axis>.motor-pos-cmd`, `<c>.<axis>.motor-vel-cmd` (float), `<c>.<axis>.amp-enable-out`;
///   per axis, in: `<c>.<axis>.motor-pos-fb` (float), `<c>.<axis>.amp-fault-in`, `<c>.<axis>.pos-lim-sw-in`,
///     `<c>.<axis>.neg-lim-sw-in` (bits: the pre-limit switches), `<c>.<axis>.current-in` [A] and
///     `<c>.<axis>.temperature-in` [°C] (float; NaN until something drives them: "not measured");
///   the component: `<c>.estop-in` (bit in: true while the e-stop chain is closed, i.e. OK), `<c>.enabled`
///     (the amplifiers are on), `<c>.fault` (the service is in FAULT), `<c>.watchdog` (bits out; the watchdog
///     toggles every period, for HAL's `watchdog`), and
///     `<c>.heartbeat-in` (float in: any value that changes every HAL servo period, for example `integ` of 1,
///     the servo thread's clock; a bit toggled at the servo rate would alias at some ratios of the two rates).
/// At start each pin is linked to the HAL signal of the same name without the `<c>.` prefix
/// (`AX.motor-pos-cmd`, `estop-in`, …) when that signal exists, so a HAL file written before dishmotiond runs
/// (packaging/hal/) wires it.
#include <memory>
#include <vector>
#include <string>

#include "dishmotion/core/error.hpp"
#include "dishmotion/operations/positioner.hpp"
#include "dishmotion/service/hardware.hpp"

namespace dishmotion::hal {

struct HalOptions {
  std::string component = "dishmotion";  ///< the HAL component's name (`<c>`)
  /// The heartbeat unchanged for this many periods: link_loss on every axis (0: no heartbeat watched).
  int heartbeat_periods = 10;
  bool link_signals = true;  ///< link the pins to the signals named like them (above)
};

/// Whether this build has the HAL back-end (LinuxCNC's hal.h and liblinuxcnchal found at configure time).
bool hal_built();

/// The HAL back-end on `p`'s axes, as component `o.component`. Throws Error naming the cause and the remedy
/// when there is no running HAL (start one: scripts/hal-sim.sh packaging/hal/sim-medicina.hal), when a
/// component of that name exists already, or when this build has no HAL.
std::unique_ptr<service::Hardware> make_hal_hardware(const operations::Positioner& p, const HalOptions& o);

/// A HAL file for the simulated plant of `p` (packaging/hal/sim-<preset>.hal is this file for the preset):
/// per axis a position loop (pid with velocity feed-forward), a motor with the axis's speed and acceleration
/// limits (limit2, integ), the pre-limit switches at the axis's switch positions (wcomp), an amplifier enable
/// gated by HAL's watchdog on the service's toggle, an estop_latch, and the servo thread's clock as the
/// heartbeat. `start` the axes' positions [m]; `switches` each axis's switch positions.
std::string sim_hal_file(const operations::Positioner& p, const std::vector<double>& start,
                         const std::vector<service::SwitchPositions>& switches, const HalOptions& o,
                         const std::string& preset);

}  // namespace dishmotion::hal
