#pragma once
// A scripted back-end for the controller (service/hardware.hpp), written against the interface alone: a
// perfect plant (each axis is where its last set point put it), counting every call it is given, with a
// drive fault, a pre-limit and a final limit switch the test sets and clears. No simulation(): to the controller these are
// real drives. Nothing it does in the loop's calls allocates.
#include <array>
#include <vector>

#include "dishmotion/service/hardware.hpp"

namespace dishmotion::testing {

class ScriptedHardware final : public service::Hardware {
 public:
  ScriptedHardware(const operations::Positioner& p, std::vector<double> start)
      : x_(std::move(start)), v_(x_.size(), 0.0) {
    for (const auto& a : p.axes()) strokes_.push_back(a.stroke);
  }
  int axes() const override { return static_cast<int>(x_.size()); }
  void activate() override { ++activations, active = true, log(kActivate); }
  void deactivate() override { ++deactivations, active = false, log(kDeactivate); }
  void error() override { ++errors, active = false, log(kError); }
  void recover() override {
    ++recoveries;
    if (!fault_cause) fault_latched = false;
    active = false;
    log(kRecover);
  }
  void read(double now, service::DriveReading* out) override {
    ++reads;
    last_read = now;
    for (std::size_t i = 0; i < x_.size(); ++i) {
      service::DriveReading& r = out[i];
      r = service::DriveReading{};
      r.position = x_[i];
      r.speed = v_[i];
      r.temperature = 293.15;
      r.limits.prelimit_positive = static_cast<int>(i) == prelimit_axis || static_cast<int>(i) == final_axis;
      r.limits.final_positive = static_cast<int>(i) == final_axis;
      r.status = fault_latched && static_cast<int>(i) == fault_axis ? service::DriveStatus::kFault
                 : active                                            ? service::DriveStatus::kEnabled
                                                                     : service::DriveStatus::kDisabled;
    }
  }
  void write(const service::SetPoint* sp) override {
    ++writes;
    if (!active) ++writes_while_inactive;
    for (std::size_t i = 0; i < x_.size(); ++i) {
      if (active) x_[i] = sp[i].position - lag[i], v_[i] = sp[i].velocity;
      last[i] = sp[i];
    }
  }
  service::SwitchPositions switches(int axis) const override {
    const Range& r = strokes_[static_cast<std::size_t>(axis)];
    return {r.lower - 2e-3, r.upper + 2e-3, r.lower - 4e-3, r.upper + 4e-3};
  }
  double warm(double) const override { return x_[0]; }
  bool emergency_stop() const override { return estop; }

  // The script.
  void drive_fault(int axis, bool on) {
    fault_axis = axis;
    fault_cause = on;
    if (on) fault_latched = true;
  }
  double position(int i) const { return x_[static_cast<std::size_t>(i)]; }
  /// Axis `i` moved to `x` (by hand, or by a drive that did not follow): read there from now on.
  void place(int i, double x) { x_[static_cast<std::size_t>(i)] = x; }

  bool estop = false;  ///< the e-stop chain open (pressed)

  // What it was told.
  enum Call { kActivate, kDeactivate, kError, kRecover };
  int activations = 0, deactivations = 0, errors = 0, recoveries = 0;
  long reads = 0, writes = 0, writes_while_inactive = 0;
  double last_read = 0.0;
  std::array<service::SetPoint, 8> last{};
  std::array<double, 8> lag{};  ///< each axis reads this far behind its set point [m] (a following error)
  std::array<Call, 64> calls{};
  int ncalls = 0;
  bool active = false;
  int fault_axis = -1, prelimit_axis = -1, final_axis = -1;  ///< the axis whose switch is pressed
  bool fault_cause = false, fault_latched = false;

 private:
  void log(Call c) {
    if (ncalls < static_cast<int>(calls.size())) calls[static_cast<std::size_t>(ncalls++)] = c;
  }
  std::vector<double> x_, v_;
  std::vector<Range> strokes_;
};

}  // namespace dishmotion::testing
