#pragma once
/// @file
/// The positioner service's commands, their answers and the command × state table (spec service.md §2-§3;
/// docs/service.md "States" and "Commands", whose table is generated from state_rule()).
///
/// Arguments are SI (m, rad, s; times in seconds since 1970-01-01 UTC), one struct per command (cmd::). JSON
/// requests are converted into a Command in one place (service.hpp's parse_command); the in-process fronts
/// build them directly.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <variant>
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

/// The commands' arguments, one struct per command, in SI units (m, rad, s; times in seconds since 1970).
/// Axes are indices into the positioner's axes; virtual axes are subreflector::Dof values as int. Each struct
/// names its kind; Command holds one of them.
namespace cmd {

using AxisValues = std::vector<std::pair<int, double>>;  ///< (axis index, value [m])

struct Enable {
  static constexpr CommandKind kind = CommandKind::kEnable;
};
struct Disable {
  static constexpr CommandKind kind = CommandKind::kDisable;
};
struct Standby {
  static constexpr CommandKind kind = CommandKind::kStandby;
};
struct Reset {
  static constexpr CommandKind kind = CommandKind::kReset;
};
/// Set a receiver up: its positions at the present elevation (then tracked with it).
struct Setup {
  static constexpr CommandKind kind = CommandKind::kSetup;
  std::string receiver;  ///< its code (KQW, …)
};
struct Park {
  static constexpr CommandKind kind = CommandKind::kPark;
};
struct Stop {
  static constexpr CommandKind kind = CommandKind::kStop;
};
/// Axes to positions, or the subreflector to a pose (or both: the named axes override the pose's).
struct Move {
  static constexpr CommandKind kind = CommandKind::kMove;
  AxisValues targets;                       ///< [m]
  std::optional<subreflector::Pose> pose;  ///< m, rad
  double start_time = 0.0;                  ///< when to start (0: at once) [s since 1970]
};
/// Offsets on axes [m] or on the subreflector's virtual axes [m or rad], user or system.
struct SetOffset {
  static constexpr CommandKind kind = CommandKind::kSetOffset;
  bool system = false;
  AxisValues axes;
  std::vector<std::pair<int, double>> virtual_axes;  ///< (subreflector::Dof as int, value [m or rad])
};
struct ClearOffset {
  static constexpr CommandKind kind = CommandKind::kClearOffset;
  bool system = false;
  int axis = -1;          ///< −1: every axis (unless virtual_axis is given)
  int virtual_axis = -1;  ///< a virtual axis's offset instead (subreflector::Dof as int)
};
struct ElevationTracking {
  static constexpr CommandKind kind = CommandKind::kElevationTracking;
  bool on = false;
};
struct SetElevation {
  static constexpr CommandKind kind = CommandKind::kSetElevation;
  double elevation = 0.0;  ///< [rad]
};
struct BeamSwitch {
  static constexpr CommandKind kind = CommandKind::kBeamSwitch;
  double throw_angle = 0.0;  ///< [rad]
  double dwell = 0.0;        ///< [s]
  char about = 'x';          ///< the mirror's rotation axis, x or y
  int cycles = 1;
};
/// To the other focus: with a receiver (at the elevation), or to positions of that focus's axes (the MSCU).
struct FocusChange {
  static constexpr CommandKind kind = CommandKind::kFocusChange;
  operations::Focus to = operations::Focus::kSecondary;
  std::string receiver;  ///< empty: the focus's default
  AxisValues positions;  ///< [m]; excludes `receiver`
};
/// An axis (or a virtual axis) over `range` about its position, at constant speed over `duration`.
struct Scan {
  static constexpr CommandKind kind = CommandKind::kScan;
  int axis = -1;
  int virtual_axis = -1;    ///< a virtual axis instead (range in m or rad)
  double range = 0.0;       ///< [m or rad]
  double duration = 0.0;    ///< [s]
  double start_time = 0.0;  ///< [s since 1970] (0: at once)
};
/// New speed and acceleration limits within the preset's (the jerk kept).
struct Configure {
  static constexpr CommandKind kind = CommandKind::kConfigure;
  std::vector<std::pair<int, motion::Limits>> limits;
};
struct SimulateFault {
  static constexpr CommandKind kind = CommandKind::kSimulateFault;
  int axis = -1;  ///< −1: every axis
  FaultKind fault = FaultKind::kDriveFault;
  bool on = true;
};
struct ProgramTrack {
  static constexpr CommandKind kind = CommandKind::kProgramTrack;
  std::vector<TrackPoint> points;  ///< in time order
};
/// An XY mount: slew to a direction.
struct Point {
  static constexpr CommandKind kind = CommandKind::kPoint;
  double azimuth = 0.0, elevation = 0.0;  ///< [rad]
};
/// An XY mount: follow an ICRS source.
struct Track {
  static constexpr CommandKind kind = CommandKind::kTrack;
  double ra = 0.0, dec = 0.0;  ///< [rad]
  double duration = 0.0;       ///< [s] (0: as long as it can)
};

}  // namespace cmd

/// A command: one of the cmd structs. Its kind is the alternative it holds (the variant's order is
/// CommandKind's, checked in commands.cpp).
class Command {
 public:
  using Args = std::variant<cmd::Enable, cmd::Disable, cmd::Standby, cmd::Reset, cmd::Setup, cmd::Park,
                            cmd::Stop, cmd::Move, cmd::SetOffset, cmd::ClearOffset, cmd::ElevationTracking,
                            cmd::SetElevation, cmd::BeamSwitch, cmd::FocusChange, cmd::Scan, cmd::Configure,
                            cmd::SimulateFault, cmd::ProgramTrack, cmd::Point, cmd::Track>;

  template <class T>
    requires std::is_constructible_v<Args, T&&> && (!std::is_same_v<std::remove_cvref_t<T>, Command>)
  Command(T&& args) : args_(std::forward<T>(args)) {}  // NOLINT: implicit, from any command's struct

  /// The command of kind `k` with its arguments' defaults (those without arguments; tests and fronts).
  static Command of(CommandKind k);

  CommandKind kind() const { return static_cast<CommandKind>(args_.index()); }
  const Args& args() const { return args_; }
  template <class T>
  const T* get() const {
    return std::get_if<T>(&args_);
  }
  template <class T>
  T* get() {
    return std::get_if<T>(&args_);
  }

 private:
  Args args_;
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
