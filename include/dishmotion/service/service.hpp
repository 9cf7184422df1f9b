#pragma once
/// @file
/// The positioner service without its sockets (spec service.md): a Controller run by a loop thread at a fixed
/// period on a real or simulated clock, the record (SQLite) written by a recorder thread, and the JSON
/// command layer that every front calls (HTTP, WebSocket, and the protocols of issue 11): requests in,
/// answers, status, events and telemetry out, with the units in the keys (`elevation_deg`, `AX_mm`, …)
/// converted here, in one place.
#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "dishmotion/presets.hpp"
#include "dishmotion/service/background.hpp"
#include "dishmotion/service/controller.hpp"
#include "dishmotion/service/record.hpp"

namespace dishmotion::service {

struct ServiceConfig {
  std::string preset = "medicina";  ///< "medicina" (the files below, empty: the presets) or "rpa" (XY mount)
  presets::PositionerFiles files;   ///< empty paths: the Medicina presets
  ControllerConfig controller;
  std::string state_dir = "dishmotion-state";
  double time_scale = 1.0;          ///< simulated clock K times real time (simulated drives only), 1 … 1000
  double retention = 30 * 86400.0;  ///< telemetry and events older than this are deleted [s]
  double start_time = 0.0;          ///< of the simulated clock [s since 1970]; 0: now
  /// The drives, built for the positioner once it is (service/hardware.hpp); empty: simulated drives. A
  /// back-end plugs in here without a change to the controller.
  std::function<std::unique_ptr<Hardware>(const operations::Positioner&, double now)> drives;
};

/// The positioner a configuration names: the preset, or Medicina's with its files. Throws InputError for an
/// unknown preset or files the preset does not take.
operations::Positioner service_positioner(const ServiceConfig& c);

/// A command request `{"command": NAME, "args": {…}}` → Command (SI). Throws InputError naming the argument,
/// its value and what it must be.
Command parse_command(const nlohmann::json& request, const operations::Positioner& p);

/// Command → its request's `args` in the API's keys and units (what parse_command reads back: the record of
/// a command an in-process front sent typed).
nlohmann::json args_json(const Command& c, const operations::Positioner& p);

/// A command's answer with its id in the record.
struct [[nodiscard]] Submitted {
  std::uint64_t id = 0;
  Answer answer;
};

/// Status → JSON (spec: summary_state, motion_state, receiver, elevation_deg, axes[], pose, offsets, faults,
/// warnings).
nlohmann::json status_json(const Status& s, const operations::Positioner& p);
nlohmann::json sample_json(const Sample& s, const operations::Positioner& p);

/// An XY mount's direction from its axes' readings (the forward kinematics, xy::XyMount::forward), as the
/// status's `pose` gives it: where the actual lengths point and where the demands do [rad]. Either is empty
/// where it does not exist: not an XY mount, or a length outside its triangle (a simulated fault can put it
/// there); `why`, when given, then receives the reason.
struct MountDirection {
  std::optional<xy::XyMount::Sky> actual, demand;
};
MountDirection mount_direction(const std::array<AxisStatus, kMaxAxes>& axis, const operations::Positioner& p,
                               std::string* why = nullptr);

/// Loop timing, for the benchmark and `status`: period lateness and compute time [s].
struct LoopStats {
  std::uint64_t periods = 0, overruns = 0;
  double late_p50 = 0, late_p99 = 0, late_max = 0;
  double compute_p50 = 0, compute_p99 = 0, compute_max = 0;
  /// Service::submit, from the call to the durable answer (the last 4096 commands) [s].
  std::uint64_t commands = 0;
  double command_p50 = 0, command_p99 = 0, command_max = 0;
};

class Service {
 public:
  /// Builds the positioner and opens the record in `state_dir` (created). Throws ConfigError/InputError.
  explicit Service(ServiceConfig c);
  ~Service();
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  void start();
  /// Every axis to rest (within its limits, on the service's clock), the record flushed (where the disk
  /// allows), threads joined. True when every axis came to rest within 10 s of real time (false too when the
  /// service was not running or is stopped already).
  bool stop();
  /// The service's clock [s since 1970].
  double now() const;

  /// Records, answers and (when accepted) queues a command: `{"id", "answer", "reason"?}`. `http_status` 200
  /// for an answer (accepted or rejected), 400 for a malformed request.
  nlohmann::json submit(const nlohmann::json& request, const std::string& front, const std::string& who,
                        int& http_status);
  /// The same, typed (the in-process fronts: rotctld, the MSCU, the demo): recorded with its arguments as
  /// the API would have them (args_json), answered, queued when accepted.
  Submitted submit(const Command& cmd, const std::string& front, const std::string& who);
  /// The loop's last status, typed (no JSON, no forward kinematics).
  Status snapshot() const;
  nlohmann::json status();
  nlohmann::json axes();
  nlohmann::json config();
  /// An XY mount's sky (for a sky plot): the directions reachable within the strokes on a 2° grid, the
  /// elevation limit and the keyholes. Null for a subreflector.
  nlohmann::json sky() const;
  // The record's reads: on read connections of their own (Store), never waiting for a command's commit
  // or the recorder, nor making them wait.
  nlohmann::json command(std::uint64_t id);
  /// The events after `since` (1 … 10 000 of them), oldest first.
  nlohmann::json events(std::uint64_t since, int limit = 1000);
  /// The last `n` events (1 … 10 000), oldest first.
  nlohmann::json last_events(int n);
  /// One page of the record's telemetry (Store::telemetry; InputError for a limit or an interval outside
  /// its range, [1, 10 000] rows and [0, 86 400] s, or a malformed cursor).
  TelemetryPage telemetry(const TelemetryQuery& query);
  /// Runs `work` on the service's background readers (Background: the lowest priority) and waits for it:
  /// the bulk reads and their encoding (the API's telemetry and events), so that no client's read delays
  /// the loop, the recorder or a command.
  void in_background(const std::function<void()>& work);
  /// The recorded positions at `time` (past): null when the record does not cover it.
  nlohmann::json position_at(double time);
  LoopStats loop_stats() const;

  /// Stream listeners (WebSocket): called from the recorder thread with each sample and event as JSON text.
  /// A listener must not block (queue and return).
  int subscribe(std::function<void(const std::string&)> listener);
  void unsubscribe(int id);

  const ServiceConfig& configuration() const { return c_; }
  const operations::Positioner& positioner() const { return controller_->positioner(); }

 private:
  void lock_state_dir();
  int lock_fd_ = -1;  ///< <state dir>/lock, held (flock) for the service's life
  Submitted record_and_submit(const Command& cmd, const std::string& args, const std::string& front,
                              const std::string& who);
  void loop();
  void recorder();
  void drain();
  ServiceConfig c_;
  std::unique_ptr<Controller> controller_;
  std::unique_ptr<SqliteStore> store_;
  std::mutex store_mutex_;            // the record: API threads and the recorder, never the loop
  mutable std::mutex command_mutex_;  // one command at a time through the command side
  // The ids of the service's own commands carried out while the record could not be written (far above
  // any id the record gives).
  std::uint64_t unrecorded_id_ = std::uint64_t{1} << 62;
  std::uint64_t last_queued_ = 0;  // the id of the last command queued for the loop (command side)
  std::atomic<bool> store_failed_said_{false};  // the recorder's failure said once on stderr
  std::mutex listeners_mutex_;
  std::map<int, std::function<void(const std::string&)>> listeners_;
  int next_listener_ = 1;
  std::thread loop_thread_, recorder_thread_;
  std::atomic<bool> running_{false}, stopping_{false};
  double t0_real_ = 0.0, t0_sim_ = 0.0;
  std::atomic<double> sim_now_{0.0};
  std::vector<std::string> axis_names_;
  // Loop timing: fixed rings, written by the loop only.
  static constexpr std::size_t kTimingRing = 1 << 16;
  std::unique_ptr<float[]> late_, compute_;
  std::atomic<std::uint64_t> timing_count_{0}, overruns_{0};
  static constexpr std::size_t kCommandRing = 4096;
  std::array<float, kCommandRing> command_time_{};  // under command_mutex_
  std::uint64_t commands_timed_ = 0;
  // Last: stopped (its threads joined) before anything they read is destroyed.
  std::once_flag background_started_;
  std::unique_ptr<Background> background_;
};

}  // namespace dishmotion::service
