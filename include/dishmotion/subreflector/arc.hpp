#pragma once
/// @file
/// The report's §3.4 "exact" equations for AZ1 moving alone (spec subreflector.md §4): Z2 and Z3 stay fixed,
/// so the mirror turns about the Z2–Z3 line and the Z1 ball moves on an arc of radius r, the stroke being the
/// chord. This is the mechanism the report used to size the error of its linear model.

#include "dishmotion/subreflector/pose.hpp"

namespace dishmotion::subreflector {

/// Pose of the mirror for a stroke ΔAZ1 = `stroke` [m] of AZ1 alone, Z2 and Z3 fixed, triangle height r [m]:
/// θx = 2·asin(ΔAZ1/(2r)); O turns about the Z2–Z3 line at distance f = r/3, so
/// y = −f·(1 − cos θx) and z = f·sin θx. (The report gives |y| = f·(1 − cos θx): O moves towards −y, North.)
/// Computed as a rigid rotation about a point of the Z2–Z3 line, so the Z2 and Z3 joints stay where they are.
/// Throws InputError if |stroke| > 2r (no such chord).
Pose arc_z1_alone(double triangle_height, double stroke);

}  // namespace dishmotion::subreflector
