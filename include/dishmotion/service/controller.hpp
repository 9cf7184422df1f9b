#pragma once
/// @file
/// The control loop and the command layer of the positioner service (spec service.md §1-§4).
///
/// Two sides. The command side (`prepare`, `dispatch`: any thread, one at a time; the Service serialises
/// them) checks a command against the state and the limits, plans it with the library's operations
/// (operations/plans.hpp) and hands the loop a ready motion through a bounded lock-free queue. The loop side
/// (`step`, its own thread, fixed period) never allocates, blocks or locks: each period it reads the drives
/// (service/hardware.hpp: simulated, or any back-end given to the constructor),
/// applies the queued messages, advances the motion (every change of target is a jerk-limited profile from
/// the axes' present state: motion/retarget.hpp, so a new command supersedes the running one without a jump),
/// checks every set point against its stroke and the focus-change interlocks, writes the drives and publishes
/// a status (seqlock) and, at the telemetry rate, a sample and the events (lock-free queues to the record).
///
/// Positions are SI (m, rad, s); time is seconds since 1970-01-01 UTC on the service's clock (real or
/// simulated).
#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dishmotion/motion/retarget.hpp"
#include "dishmotion/operations/plans.hpp"
#include "dishmotion/operations/safety.hpp"
#include "dishmotion/service/commands.hpp"
#include "dishmotion/service/drive.hpp"
#include "dishmotion/service/hardware.hpp"
#include "dishmotion/service/spsc.hpp"
#include "dishmotion/sky/observer.hpp"

namespace dishmotion::service {

inline constexpr int kMaxAxes = motion::kMaxAxes;

/// The subreflector's virtual axes: its pose coordinates subreflector::Dof kX … kThetaY (x, y, z [m], θx, θy
/// [rad]), named by subreflector::dof_name; a five-axis mechanism has no θz.
inline constexpr int kVirtualAxes = 5;
/// The pose coordinate a virtual axis index names.
inline subreflector::Dof virtual_dof(int k) { return static_cast<subreflector::Dof>(k); }

/// How a command ended (an event).
enum class Completion : std::uint8_t { kNone, kDone, kFailed, kSuperseded };
std::string_view to_string(Completion c);

/// An event: a state change, a completion, a fault or warning (with the axis, the value and the limit).
struct Event {
  enum class Kind : std::uint8_t { kState, kCompletion, kFault, kWarning, kInfo, kRejection };
  Kind kind = Kind::kInfo;
  double time = 0.0;
  std::uint64_t command = 0;  ///< the command it completes (kCompletion)
  Completion completion = Completion::kNone;
  Refusal refusal = Refusal::kNone;  ///< why (kRejection)
  std::int8_t axis = -1;
  double value = 0.0, limit = 0.0;  ///< SI
  char text[200] = {};
};
std::string_view to_string(Event::Kind k);

struct AxisStatus {
  double demand = 0.0, actual = 0.0, error = 0.0, speed = 0.0;  ///< m, m/s
  double demand_velocity = 0.0, demand_acceleration = 0.0;      ///< of the demand [m/s, m/s²]
  double current = 0.0, torque = 0.0, temperature = 0.0;        ///< A, N·m, K
  double user_offset = 0.0, system_offset = 0.0;                ///< m
  LimitSwitches limits;
  DriveStatus drive = DriveStatus::kDisabled;
  std::uint8_t simulated = 0;  ///< simulated faults active on the drive (bits: FaultKind)
};

/// Why a fault or warning bit is set: the axis (−1: none) and the text of the event that set it, with its
/// value and limit in the operators' units.
struct Note {
  std::int8_t axis = -1;
  char text[120] = {};
};
inline constexpr int kFaultBits = 11, kWarningBits = 5;

/// What the loop publishes each period (fixed size: copied without allocation).
struct Status {
  double time = 0.0;
  SummaryState summary = SummaryState::kStandby;
  MotionState motion = MotionState::kUnconfigured;
  char receiver[16] = {};
  double elevation = 0.0;  ///< the elevation the positions follow [rad]
  bool elevation_known = false, elevation_stale = false, elevation_tracking = false;
  bool moving = false;
  int axes = 0;
  std::array<AxisStatus, kMaxAxes> axis{};
  /// The offsets set on the virtual axes (set_offset x_mm, …; [m, rad]): shown as such, applied as the axis
  /// offsets they were converted to (included in each axis's user_offset, system_offset).
  std::array<double, kVirtualAxes> virtual_user{}, virtual_system{};
  std::uint32_t faults = 0;                       ///< bits: FaultKind, plus kFollowingError, kInterlock
  std::uint32_t warnings = 0;                     ///< bits: kWarnElevationStale, kWarnQueueFull, …
  std::array<Note, kFaultBits> fault_note{};      ///< per fault bit, while it is set
  std::array<Note, kWarningBits> warning_note{};  ///< per warning bit, while it is set
  std::uint64_t active_command = 0;
  std::uint64_t applied = 0;  ///< the id of the last command the loop has taken from its queue
  std::uint64_t periods = 0, overruns = 0;
  /// Set points the loop's last guard refused (each a FAULT): a defect of the command side, 0 in a sound run.
  std::uint64_t guard_refusals = 0;
  double compute_time = 0.0;  ///< of the last period [s]
  bool estop_input = false;   ///< the drives' external emergency-stop chain is open (Hardware::emergency_stop)
};
inline constexpr std::uint32_t kFaultFollowingError = 1U << 8, kFaultInterlock = 1U << 9,
                               kFaultLimitSwitch = 1U << 10;
/// The faults that stop the drives at once (IEC 60204-1 stop category 0): every amplifier off in the period
/// the fault is seen, the brakes hold. They are the faults after which a set point no longer moves every axis
/// as planned: the external e-stop chain, a drive reporting its own fault (its amplifier is off already), a
/// lost link (set points no longer reach a drive), a final limit switch (wired to cut its drive's power).
/// Every other fault is category 1: every axis brakes to rest under control, then every amplifier goes off.
/// docs/service.md ("The loop") gives the reasons.
inline constexpr std::uint32_t kFaultsStopAtOnce = 1U << static_cast<int>(FaultKind::kEmergencyStop) |
                                                   1U << static_cast<int>(FaultKind::kDriveFault) |
                                                   1U << static_cast<int>(FaultKind::kLinkLoss) | kFaultLimitSwitch;
inline constexpr std::uint32_t kWarnElevationStale = 1U << 0, kWarnQueueFull = 1U << 1,
                               kWarnTrackUnderrun = 1U << 2, kWarnTrackOutOfStroke = 1U << 3,
                               kWarnStore = 1U << 4;  ///< the record cannot be written (store_failing)

/// A telemetry sample (spec §5).
struct Sample {
  double time = 0.0;
  SummaryState summary = SummaryState::kStandby;
  MotionState motion = MotionState::kUnconfigured;
  double elevation = 0.0;
  std::uint32_t faults = 0;    ///< latched faults (Status::faults' bits)
  std::uint32_t warnings = 0;  ///< active warnings (Status::warnings' bits)
  int axes = 0;
  std::array<AxisStatus, kMaxAxes> axis{};
};

struct ControllerConfig {
  double period = 0.01;                      ///< control period [s] (100 Hz; ≥ 1 kHz sustained)
  double telemetry_interval = 0.1;           ///< [s] (10 Hz)
  double elevation_stale = 10.0;             ///< no set_elevation for this long: warn and hold [s]
  double following_error = 5e-3;             ///< beyond it on any axis: FAULT [m]
  double ambient = units::kStandardAmbient;  ///< of the simulated drives [K]
  bool simulated = true;  ///< simulated drives (the Controller sets it from its back-end: Hardware::simulation())
  sky::Site site;  ///< where the antenna is (an XY mount's track); an empty name: none, track refused
};

struct Motion;  // a planned operation (controller.cpp)

class Controller {
 public:
  /// Simulated drives on `p`'s axes, at rest at the secondary focus's rest state, STANDBY.
  Controller(operations::Positioner p, ControllerConfig c, double now);
  /// On `hardware` (one drive per axis of `p`, in its order; InputError otherwise): the axes are taken over
  /// where its first reading finds them, STANDBY.
  Controller(operations::Positioner p, ControllerConfig c, double now, std::unique_ptr<Hardware> hardware);
  ~Controller();
  Controller(const Controller&) = delete;
  Controller& operator=(const Controller&) = delete;

  const operations::Positioner& positioner() const { return p_; }
  const ControllerConfig& config() const { return c_; }
  /// The axes' limits as configured now (configure changes them within the preset's). Command side.
  const std::vector<motion::Limits>& limits() const { return cmd_limits_; }
  /// Where axis `i`'s limit switches are (its drive's; constant, any thread).
  SwitchPositions switches(int i) const { return hw_->switches(i); }
  /// Whether the drives are simulated (simulate_fault and a faster clock need them).
  bool simulated() const { return sim_ != nullptr; }

  // ---- command side ----
  /// What makes a command's answer durable (the record's transaction): called once per submit() with the
  /// controller's answer, before anything of an accepted command takes effect (reaches the loop, the track's
  /// points or the elevation). Empty when it holds; otherwise why not, and the command is then dropped (it
  /// never runs) and refused with code store and that reason.
  using Record = std::function<std::string(const Answer&)>;
  /// Whether the record is failing (the command side's store found it so): the loop shows warning kWarnStore
  /// while it is, with an event when it starts and when it ends. Nothing else changes: the loop goes on
  /// holding or moving the axes as commanded.
  void store_failing(bool failing) { store_failing_.store(failing, std::memory_order_relaxed); }
  /// Checks and plans `cmd` (id `id`, at time `now`), has its answer recorded (`record`, when given), and,
  /// when accepted and recorded, queues it for the loop.
  Answer submit(const Command& cmd, std::uint64_t id, double now, const Record& record = {});

  // ---- loop side ----
  /// One control period at time `now`.
  void step(double now);

  /// Loop side, while it waits for the next period: reads (without changing anything) what step() will use,
  /// so that the period starts with its data in the cache (after 10 ms of other threads it is not).
  void warm() const;

  // ---- any thread ----
  Status status() const;
  /// The record's consumer: events and samples in order. False when there is none.
  bool next_event(Event& e) { return events_.pop(e); }
  bool next_sample(Sample& s) { return samples_.pop(s); }
  /// The next period publishes a telemetry sample whatever the telemetry rate (the last one, at shutdown).
  void sample_next() { last_sample_ = -1e300; }

 private:
  struct Message;
  Answer check_state(const Command& cmd, const Status& s) const;
  /// Where the demands of `s` go if every axis brakes now as hard as its limits allow: `far`, each axis's
  /// farthest position on the way (a supersede's profile passes no farther), and `rest`, where it stops
  /// [m, offsets included]. Equal to the demands for axes at rest.
  void braking_envelope(const Status& s, std::array<double, kMaxAxes>& far, std::array<double, kMaxAxes>& rest) const;
  /// The safety rules on the way from the demands of `s` through the braking envelope to `to`: a verdict,
  /// and `from` set to where the next step starts (the braked rest).
  operations::SafetyVerdict check_from_motion(const Status& s, const std::array<double, kMaxAxes>& to,
                                              std::array<double, kMaxAxes>& from) const;
  // The command side's handlers, one per family (submit dispatches): each checks its command and fills the
  // loop's message; nothing is queued until submit has them all.
  using Contribution = std::array<std::array<double, kMaxAxes>, kVirtualAxes>;
  /// submit() before its record: `commit` makes an acceptance durable just before it takes effect (its
  /// answer, when refused, is returned instead); refusals are left to submit() to record.
  using Commit = std::function<Answer(const Answer&)>;
  Answer check_reset(const Status& s) const;
  Answer set_elevation(const cmd::SetElevation& c, double now, const Commit& commit);
  // The offsets: the message starts from the queued ones; set or clear changes it (and the virtual axes'
  // contributions); check_offsets applies the safety rules to the result.
  void queued_offsets_into(Message& msg) const;
  Answer set_offsets(const cmd::SetOffset& c, const Status& s, Message& msg, Contribution& contribution) const;
  void clear_offsets(const cmd::ClearOffset& c, Message& msg, Contribution& contribution) const;
  Answer check_offsets(std::string_view what, const Status& s, double now, const Message& msg);
  Answer prepare_configure(const cmd::Configure& c, Message& msg);
  Answer prepare_fault(const cmd::SimulateFault& c, Message& msg);
  Answer prepare_motion(const Command& cmd, const Status& s, std::uint64_t id, double now, Message& msg,
                        std::vector<std::array<double, kMaxAxes>>& pending_plan) const;
  Answer decide(const Command& cmd, std::uint64_t id, double now, const Commit& commit);
  Answer submit_program_track(const cmd::ProgramTrack& c, const Status& s, std::uint64_t id, double now,
                              bool restart, const Commit& commit);
  Answer plan_sky_track(const cmd::Track& c, cmd::ProgramTrack& track, double now) const;
  /// Null when refused: then `refusal` says why.
  std::unique_ptr<Motion> plan(const Command& cmd, const Status& s, std::uint64_t id, double now,
                               Answer& refusal) const;
  // One planner per family of motion (plan dispatches): false when refused (the plan's refusal says why).
  struct Plan;
  bool plan_setup_motion(Plan& x, const cmd::Setup& c) const;
  bool plan_focus_change_motion(Plan& x, const cmd::FocusChange& c) const;
  bool plan_park_motion(Plan& x) const;
  bool plan_stop_motion(Plan& x) const;
  bool plan_move_motion(Plan& x, const cmd::Move& c) const;
  bool plan_point_motion(Plan& x, const cmd::Point& c) const;
  bool plan_beam_switch_motion(Plan& x, const cmd::BeamSwitch& c) const;
  bool plan_scan_motion(Plan& x, const cmd::Scan& c) const;
  bool plan_virtual_scan_motion(Plan& x, const cmd::Scan& c) const;
  /// Sets warning `bit` and, when it was clear, notes why (Status::warning_note).
  void warn(std::uint32_t bit, int axis, const char* text);
  void emit(Event::Kind kind, const char* text, std::uint64_t command = 0, Completion c = Completion::kNone,
            int axis = -1, double value = 0.0, double limit = 0.0);
  void apply(const Message& m);
  /// apply's largest parts: enabling (the axes taken over where they are), and a motion's start.
  void enable(std::uint64_t id);
  void start(Motion* motion);
  void set_summary(SummaryState s);
  void set_motion(MotionState s);
  void end_motion(Completion c, const char* why);
  /// Ends the running motion cut short (disable, standby, a fault), leaving a true motion state.
  void interrupt_motion(Completion c, const char* why);
  void retire(Motion* m);
  void set_table(Motion* owner);
  void fault(std::uint32_t bit, int axis, double value, double limit, const char* what);
  void brake_all();
  void stop_at_once();  ///< every amplifier off now (kFaultsStopAtOnce)
  void detect_faults();
  void advance_motion();
  // advance_motion's parts: the goals of a program track and of elevation tracking, a new profile when the
  // goal moved, and the motion's progress once this period's set points are written.
  void program_track_goal();
  void tracking_goal();
  void retarget(const std::array<double, kMaxAxes>& gp, const std::array<double, kMaxAxes>& gv, bool track);
  void progress(bool arrived, const std::array<double, kMaxAxes>& x);
  void goal(int i, double& position, double& velocity) const;
  bool check_set_points(const std::array<double, kMaxAxes>& x);
  void publish();

  operations::Positioner p_;
  operations::SafetyRules safety_{p_};  ///< the set-point rules, for the command side and the loop
  ControllerConfig c_;
  int n_ = 0;
  std::vector<motion::Limits> limits_;      ///< the loop's
  std::vector<motion::Limits> cmd_limits_;  ///< the command side's copy (configure sends the loop its own)
  std::vector<motion::Limits> hard_limits_;
  std::unique_ptr<Hardware> hw_;
  Simulation* sim_ = nullptr;                   ///< hw_'s simulation, or null (real drives)
  std::array<DriveReading, kMaxAxes> reading_{};  ///< this period's (loop side)
  std::array<SetPoint, kMaxAxes> set_point_{};    ///< this period's (loop side)
  int zp_ = -1;
  std::uint32_t subreflector_mask_ = 0;

  // Queues: command side → loop, loop → command side (retired motions), loop → record.
  std::unique_ptr<SpscQueue<Message>> to_loop_;  ///< Message is complete in controller.cpp
  SpscQueue<Motion*> retired_{256};
  SpscQueue<TrackPoint> points_{kMaxTrackPoints};  ///< program-track points, command side → loop
  double last_point_time_ = -1.0;                  ///< command side: the last point queued
  std::uint32_t track_mask_ = 0;                   ///< command side: the axes of the program track
  std::uint64_t track_id_ = 0;                     ///< command side: the command that started it
  std::uint64_t last_motion_id_ = 0;               ///< command side: the last motion sent to the loop
  /// Command side: the last waypoint motion's steps (every axis, without offsets), its id and when it was
  /// sent, so that offsets sent while it may still run are checked with its whole remaining plan.
  std::vector<std::array<double, kMaxAxes>> last_plan_;
  std::uint64_t last_plan_id_ = 0;
  double last_plan_time_ = 0.0;
  bool last_plan_seen_ = false;  ///< the loop has shown it running
  SpscQueue<Event> events_{8192};
  SpscQueue<Sample> samples_{4096};
  std::atomic<bool> estop_{false};
  std::atomic<bool> store_failing_{false};
  std::vector<double> max_temperature_;  ///< of each axis's motor winding [K]
  /// Command side: the axis offsets each virtual-axis offset was converted to, [user, system][virtual][axis].
  std::array<std::array<std::array<double, kMaxAxes>, kVirtualAxes>, 2> virtual_contribution_{};
  /// Command side: the offsets of the last offset message queued (the loop applies exactly these; nothing
  /// else changes its offsets), each set_offset/clear_offset building on them [m, rad].
  struct QueuedOffsets {
    std::array<double, kMaxAxes> user{}, system{};
    std::array<double, kVirtualAxes> virtual_user{}, virtual_system{};
  } queued_offsets_;

  // Published status (seqlock).
  mutable std::atomic<std::uint64_t> seq_{0};
  Status published_{};

  // Elevation source (command side writes, loop reads).
  std::atomic<double> elevation_{units::kReferenceElevation}, elevation_time_{-1.0};

  // Loop state (loop thread only).
  Status s_{};
  Motion* motion_ = nullptr;
  std::size_t waypoint_ = 0;
  double waypoint_since_ = -1.0;  ///< arrival time at the current waypoint, −1 while moving
  std::array<double, kMaxAxes> base_{}, user_{}, system_{};
  std::array<motion::State, kMaxAxes> demand_{};
  motion::Retarget profile_;
  double profile_start_ = 0.0, demand_time_ = 0.0;  ///< the profile's t = 0; when demand_ was written
  std::array<double, kMaxAxes> profile_goal_{}, profile_goal_v_{};
  bool profile_valid_ = false, braking_ = false;
  bool actual_in_zone_ = false;  ///< the actual positions were in the interlock zone last period
  const double* track_table_ = nullptr;  ///< positions every 0.1° of elevation, owned by table_motion_
  Motion* table_motion_ = nullptr;
  double now_ = 0.0, last_sample_ = -1e300, last_time_ = 0.0;
  // Program track (loop side): a fixed ring of the points taken from points_.
  std::unique_ptr<TrackPoint[]> ring_{new TrackPoint[kMaxTrackPoints]};
  int ring_head_ = 0, ring_size_ = 0;
  bool underrun_ = false;
  std::array<double, kMaxAxes> track_v_{};  ///< the program track's speed per axis [m/s]
};

}  // namespace dishmotion::service
