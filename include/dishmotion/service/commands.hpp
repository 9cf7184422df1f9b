#pragma once
/// @file
/// The positioner service's commands, their answers and the command × state table (spec service.md §2-§3;
/// docs/service.md "States" and "Commands", whose table is generated from state_rule()).
///
/// Arguments are SI (m, rad, s; times in seconds since 1970-01-01 UTC). JSON requests are converted into a
/// Command in one place (service.hpp's parse_command); the in-process fronts build them directly.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "dishmotion/motion/retarget.hpp"
#include "dishmotion/operations/plans.hpp"
#include "dishmotion/service/drive.hpp"
#include "dishmotion/subreflector/pose.hpp"

namespace dishmotion::service {

enum class SummaryState : std::uint8_t { kOffline, kStandby, kDisabled, kEnabled, kFault };
enum class MotionState : std::uint8_t {
  kUnconfigured,
  kStarting,
  kReady,
  kTracking,
  kScanning,
  kBeamSwitching,
  kTransferToPrimary,
  kTransferToSecondary,
  kParking,
  kParked,
  kStopping,
};
inline constexpr int kSummaryStates = 5, kMotionStates = 11;
std::string_view to_string(SummaryState s);
std::string_view to_string(MotionState s);

enum class CommandKind : std::uint8_t {
  kEnable,
  kDisable,
  kStandby,
  kReset,
  kSetup,
  kPark,
  kStop,
  kMove,
  kSetOffset,
  kClearOffset,
  kElevationTracking,
  kSetElevation,
  kBeamSwitch,
  kFocusChange,
  kScan,
  kConfigure,
  kSimulateFault,
  kProgramTrack,
  kPoint,  ///< an XY mount: slew to a direction (azimuth, elevation)
  kTrack,  ///< an XY mount: follow an ICRS source (a program track of the mount's lengths)
};
inline constexpr int kCommandKinds = 20;
std::string_view to_string(CommandKind k);
/// Commands only a subreflector positioner has (a move by pose too), and those only an XY mount has.
bool subreflector_only(CommandKind k);
bool xy_only(CommandKind k);

/// Why a command was refused: one documented set (docs/service.md "Refusal codes"), in the API's answer as
/// `"code"`, in the record, the rejection events, and the Tango and INDI errors. The protocol fronts map
/// them to their own codes (rotctld, the MSCU: refused_by_state()).
enum class Refusal : std::uint8_t {
  kNone,       ///< accepted
  kState,      ///< the present state: not enabled, a fault or its cause still active, busy, setup first
  kQueueFull,  ///< the loop's command queue or the program track's point queue is full
  kElevation,  ///< no fresh elevation to follow (send set_elevation)
  kStroke,     ///< a target or a step of the plan outside an axis's stroke (its offsets included)
  kInterlock,  ///< the focus-change interlocks (the receivers' zone, the mirror still while they are down)
  kSpeed,      ///< a speed, acceleration or duty over what the axis or its motor may do
  kReach,      ///< a pose, direction or length the mechanism cannot reach (pose limits, keyhole, horizon)
  kArgument,   ///< malformed, unknown or inconsistent arguments, or a command this positioner does not have
  kStore,      ///< the record could not be written: the command was not carried out
};
inline constexpr int kRefusals = 10;
std::string_view to_string(Refusal r);
/// Refused by the present state (the same command may be accepted later), not by the command's values.
constexpr bool refused_by_state(Refusal r) {
  return r == Refusal::kState || r == Refusal::kQueueFull || r == Refusal::kElevation || r == Refusal::kStore;
}

/// A program-track point: where the named axes are at time `time` [s since 1970, m].
struct TrackPoint {
  std::uint64_t track = 0;  ///< the program_track command that started the track (set by the controller)
  double time = 0.0;
  std::uint32_t mask = 0;  ///< the axes it names
  std::array<double, motion::kMaxAxes> position{};
};
/// The most points queued ahead (at DISCOS's 0.2 s, 13 minutes).
inline constexpr int kMaxTrackPoints = 4096;

/// A command with its arguments in SI units.
struct Command {
  CommandKind kind = CommandKind::kStop;
  std::string receiver;                         ///< setup, focus_change
  std::vector<std::pair<int, double>> strokes;  ///< move, set_offset: (axis index, value [m])
  std::optional<subreflector::Pose> pose;       ///< move by pose (m, rad)
  double elevation = 0.0;                       ///< set_elevation [rad]
  bool on = false;                              ///< elevation_tracking, simulate_fault
  double throw_angle = 0.0, dwell = 0.0;        ///< beam_switch [rad, s]
  char about = 'x';
  int cycles = 1;
  operations::Focus focus = operations::Focus::kSecondary;
  int axis = -1;            ///< clear_offset (−1: all), scan, simulate_fault (−1: every axis)
  bool system = false;      ///< offsets: system (true) or user
  double range = 0.0;       ///< scan [m]
  double duration = 0.0;    ///< scan [s]
  double start_time = 0.0;  ///< scan, move: when to start (0: at once) [s since 1970]
  FaultKind fault = FaultKind::kDriveFault;
  std::vector<std::pair<int, motion::Limits>> limits;  ///< configure (velocity, acceleration; jerk kept)
  std::vector<TrackPoint> points;                      ///< program_track, in time order
  /// set_offset on the subreflector's virtual axes (subreflector::Dof kX…kThetaY as int, value [m or rad])
  std::vector<std::pair<int, double>> virtual_offsets;
  int virtual_axis = -1;       ///< clear_offset, scan: a virtual axis instead of `axis` (range in m or rad)
  double azimuth = 0.0;        ///< point [rad] (with `elevation`)
  double ra = 0.0, dec = 0.0;  ///< track: ICRS [rad] (with `duration`, 0: longest)
};

/// The answer to a command, at once.
struct [[nodiscard]] Answer {
  bool accepted = false;
  std::string reason;     ///< when refused: the value and the limit, or the state
  bool complete = false;  ///< accepted and already done (set_elevation, points appended to a running track)
  Refusal code = Refusal::kNone;  ///< when refused: why, from the documented set

  static Answer accept() { return Answer{true, {}, false, Refusal::kNone}; }
  static Answer done() { return Answer{true, {}, true, Refusal::kNone}; }
  static Answer refuse(Refusal code, std::string why) { return Answer{false, std::move(why), false, code}; }
  bool by_state() const { return refused_by_state(code); }
};

/// The command × state table: in which summary states a command is taken, and in which motion states it is
/// refused (in any summary state). Further rules that depend on more than the two states (configure only
/// when stationary, reset only once the cause is gone, enable only within the strokes) are check_state's.
struct StateRule {
  std::uint8_t summaries = 0;  ///< bits (1 << SummaryState) in which it is taken
  std::uint16_t refused = 0;   ///< bits (1 << MotionState) in which it is refused
  const char* why = "";        ///< the rule's reason when the motion state refuses it
};
const StateRule& state_rule(CommandKind k);
/// The table's verdict on `k` in the states given: accepted, or refused with code `state` and the reason.
Answer check_state(CommandKind k, SummaryState summary, MotionState motion);
/// The table in Markdown (docs/service.md carries it; a test checks that the two agree).
std::string state_table_markdown();

}  // namespace dishmotion::service
