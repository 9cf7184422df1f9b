#pragma once
/// @file
/// The drives behind the control loop (spec service.md §1, "drives behind one interface"), as ros2_control's
/// system interface has them: the loop owns read → update → write at every period, and a back-end implements
/// a lifecycle and the two per-period calls for all of its axes at once. The simulated back-end is one
/// (SimulatedHardware, below); a real one (a fieldbus, LinuxCNC's HAL) implements the same calls and is
/// plugged into the Controller without touching it.
///
/// The loop's calls (read, write, activate, deactivate, error, recover, warm) must not allocate, lock or
/// block: they run in the real-time thread at every period. What only a simulation can do (the load's
/// elevation, injected faults) is behind simulation(), null for real drives: the service then refuses
/// simulate_fault with its reason.
#include <cstdint>
#include <memory>
#include <vector>

#include "dishmotion/service/drive.hpp"

namespace dishmotion::service {

/// One axis's set point for a period: position [m], velocity [m/s] and acceleration [m/s²] (feed-forward).
struct SetPoint {
  double position = 0.0, velocity = 0.0, acceleration = 0.0;
};

/// What only a simulated plant offers.
class Simulation {
 public:
  virtual ~Simulation() = default;
  /// The elevation [rad] that sets the loads' forces.
  virtual void set_elevation(double elevation) = 0;
  /// Sets or clears a simulated fault on `axis` (−1: every axis). An emergency stop is the service's.
  virtual void simulate(FaultKind kind, int axis, bool on) = 0;
  /// The simulated faults active on `axis` (bits: FaultKind).
  virtual std::uint8_t simulated(int axis) const = 0;
};

class Hardware {
 public:
  virtual ~Hardware() = default;
  virtual int axes() const = 0;
  // ---- lifecycle (ros2_control's states: configured → active ⇄ inactive, error → recovered) ----
  /// Amplifiers on, holding where the axes are (ENABLED).
  virtual void activate() = 0;
  /// Amplifiers off, brakes applied (DISABLED, STANDBY, a stop come to rest in FAULT).
  virtual void deactivate() = 0;
  /// The loop has latched a fault that forbids power (an emergency stop, a set point it refused): amplifiers
  /// off in this period, and whatever a back-end signals for it (a fault output).
  virtual void error() = 0;
  /// A reset: clears what latched where its cause is gone (the readings then say what remains); inactive.
  virtual void recover() = 0;
  /// The service's summary state entered (true) or left (false) FAULT, whatever the fault: for a back-end
  /// that shows it (HAL's `<c>.fault`). The amplifiers are the lifecycle's calls, not this.
  virtual void faulted(bool /*on*/) {}
  // ---- every period ----
  /// First: every axis's reading at time `now` [s] into out[0 … axes()−1] (a simulation advances to `now`;
  /// a second call with the same `now` reads again and changes nothing).
  virtual void read(double now, DriveReading* out) = 0;
  /// Last: every axis's set point (written only while active).
  virtual void write(const SetPoint* set_points) = 0;
  /// The external emergency-stop chain, as read by the last read(): true while it is open (pressed). The
  /// loop latches the emergency_stop fault on it, and a reset is refused while it stays open. Simulated
  /// drives have none (their emergency stop is simulate_fault's).
  virtual bool emergency_stop() const { return false; }
  /// Where `axis`'s limit switches are [m] (constant; any thread).
  virtual SwitchPositions switches(int axis) const = 0;
  /// While the loop waits for its next period (`period` [s] ahead): reads what read() and write() will use,
  /// changing nothing, so that the period starts with it in the cache. Returns a value to keep (unused).
  virtual double warm(double period) const = 0;
  /// The simulation's controls; null for real drives.
  virtual Simulation* simulation() { return nullptr; }
};

/// Simulated drives (drive.hpp's SimulatedDrive) on a positioner's axes, at `start` [m] each, at rest.
class SimulatedHardware final : public Hardware, public Simulation {
 public:
  SimulatedHardware(const operations::Positioner& p, const std::vector<double>& start, double ambient,
                    double now);
  int axes() const override { return static_cast<int>(drives_.size()); }
  void activate() override;
  void deactivate() override;
  void error() override { deactivate(); }
  void recover() override;
  void read(double now, DriveReading* out) override;
  void write(const SetPoint* set_points) override;
  SwitchPositions switches(int axis) const override;
  double warm(double period) const override;
  Simulation* simulation() override { return this; }

  void set_elevation(double elevation) override;
  void simulate(FaultKind kind, int axis, bool on) override;
  std::uint8_t simulated(int axis) const override;

 private:
  std::vector<SimulatedDrive> drives_;
};

}  // namespace dishmotion::service
