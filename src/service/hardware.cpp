#include "dishmotion/service/hardware.hpp"

#include <fmt/format.h>

#include "dishmotion/core/error.hpp"

namespace dishmotion::service {

SimulatedHardware::SimulatedHardware(const operations::Positioner& p, const std::vector<double>& start,
                                     double ambient, double now) {
  if (start.size() != p.axes().size())
    throw InputError(fmt::format("simulated drives: {} start positions for {} axes", start.size(),
                                 p.axes().size()));
  drives_.reserve(start.size());
  for (std::size_t i = 0; i < start.size(); ++i) {
    const operations::Axis& a = p.axes()[i];
    drives_.emplace_back(a, p.drive_of(a).actuator, start[i], ambient, now);
  }
}

void SimulatedHardware::activate() {
  for (auto& d : drives_) d.enable();
}

void SimulatedHardware::deactivate() {
  for (auto& d : drives_) d.disable();
}

void SimulatedHardware::recover() {
  for (auto& d : drives_) d.reset();
  for (auto& d : drives_) d.disable();
}

void SimulatedHardware::read(double now, DriveReading* out) {
  for (std::size_t i = 0; i < drives_.size(); ++i) {
    drives_[i].advance(now);
    out[i] = drives_[i].read();
  }
}

void SimulatedHardware::write(const SetPoint* sp) {
  for (std::size_t i = 0; i < drives_.size(); ++i)
    drives_[i].set_point(sp[i].position, sp[i].velocity, sp[i].acceleration);
}

SwitchPositions SimulatedHardware::switches(int axis) const {
  return drives_[static_cast<std::size_t>(axis)].switches();
}

double SimulatedHardware::warm(double period) const {
  double sink = 0.0;
  for (const auto& d : drives_) sink += d.rehearse(period);  // the same sub-steps, nothing changed
  return sink;
}

void SimulatedHardware::set_elevation(double elevation) {
  for (auto& d : drives_) d.set_elevation(elevation);
}

void SimulatedHardware::simulate(FaultKind kind, int axis, bool on) {
  for (std::size_t i = 0; i < drives_.size(); ++i)
    if (axis < 0 || static_cast<std::size_t>(axis) == i) drives_[i].simulate(kind, on);
}

std::uint8_t SimulatedHardware::simulated(int axis) const {
  const SimulatedDrive& d = drives_[static_cast<std::size_t>(axis)];
  std::uint8_t bits = 0;
  for (int k = 0; k < kFaultKinds; ++k)
    if (d.fault_active(static_cast<FaultKind>(k))) bits |= static_cast<std::uint8_t>(1U << k);
  return bits;
}

}  // namespace dishmotion::service
