#pragma once
/// @file
/// Choosing a motor from a catalogue (spec drives.md §3): the ten checks run over every candidate; the
/// passing motors ranked smallest first, and for each failing one the check that failed. And the report's
/// iteration (§2.1): size without the motor's inertia, pick, add its inertia, check, and move up until a
/// motor passes.

#include <string_view>
#include <vector>

#include "dishmotion/drives/checks.hpp"

namespace dishmotion::drives {

struct Candidate {
  int index = 0;                   ///< in the catalogue
  double continuous_torque = 0.0;  ///< [N·m], the ranking key (then rotor inertia)
  double rms_margin = 0.0;         ///< margin of the rms check
  double temperature = 0.0;        ///< [K] reached
};

struct Rejection {
  int index = 0;
  std::string_view failed_check;
  double margin = 0.0;
};

struct Selection {
  std::vector<Candidate> passing;  ///< smallest (continuous torque, then rotor inertia) first
  std::vector<Rejection> failing;  ///< in catalogue order
};

/// Runs the checks for `a` and `c` at `ambient` over every motor of `catalog` (each validated first: an
/// invalid motor is an InputError naming it).
Selection select_motors(const Actuator& a, const MotionCycle& c, double ambient,
                        const std::vector<Motor>& catalog);

/// One step of the report's iteration.
struct SizingStep {
  int motor = -1;              ///< catalogue index tried (−1: none large enough)
  double required_peak = 0.0;  ///< [N·m] with the inertia known at this step
  double required_rms = 0.0;   ///< [N·m]
  bool pass = false;
};
/// Starts with no motor inertia, picks the smallest motor whose peak and continuous torque cover the
/// requirement, re-checks with its inertia, and moves on; at most catalog.size() steps.
std::vector<SizingStep> iterate_motor_choice(const Actuator& a, const MotionCycle& c, double ambient,
                                             const std::vector<Motor>& catalog);

}  // namespace dishmotion::drives
