#pragma once
/// @file
/// Tables 1 and 2 of the report (moto.xls, §3.5; spec subreflector.md §5), regenerated: the strokes that
/// point feeds around the vertex-room circle by rotating the mirror about the primary focus, and the same
/// strokes fed back through the direct equations. The report's method (linear model, §3.5 formula) is set
/// beside the exact one (exact rigid rotation about F, exact mechanism).
///
/// Convention: a feed at polar angle φ on the vertex circle at angular radius Θ is pointed by the rotation
/// θx = Θ·cos φ, θy = Θ·sin φ about the focus (φ = 0: a pure θx rotation; φ = 90°: a pure θy rotation).

#include <vector>

#include "dishmotion/subreflector/pose.hpp"
#include "dishmotion/subreflector/subreflector.hpp"

namespace dishmotion::subreflector {

struct FeedTableOptions {
  double theta = 0.0698131700797732;  ///< Θ, angular radius of the feed circle [rad] (4°)
  double step = 0.174532925199433;    ///< step of the polar angle φ [rad] (10°: 36 rows)
};

struct FeedRow {
  double phi = 0.0;      ///< polar angle of the feed [rad]
  double theta_x = 0.0;  ///< imposed rotation about the focus [rad]
  double theta_y = 0.0;  ///< [rad]
  // Table 2 (inverse), the report's method. Readings [m] in actuator order.
  ActuatorVector simple_x;  ///< for θx alone
  ActuatorVector simple_y;  ///< for θy alone
  ActuatorVector combined;  ///< for (θx, θy): equals simple_x + simple_y (superposition)
  // Table 1 (direct): the strokes above through the direct equations.
  Pose direct_pose;  ///< from `combined`: must equal the §3.5 pose (−D·tan θy, D·tan θx, 0, θx, θy)
  double simple_theta_x = 0.0;  ///< θx from `simple_x` alone [rad]
  double simple_theta_y = 0.0;  ///< θy from `simple_y` alone [rad]
  // The exact method.
  Pose exact_pose;       ///< exact rigid rotation about F
  ActuatorVector exact;  ///< readings of the exact mechanism for exact_pose [m]
};

struct FeedTable {
  FeedTableOptions options;
  std::vector<FeedRow> rows;
  double position_disagreement = 0.0;  ///< max |table 1 − what table 2 imposed| over x, y, z [m]
  double angle_disagreement = 0.0;     ///< the same over θx, θy, and the simple rotations [rad]
  double max_exact_difference = 0.0;   ///< max |exact − combined| reading [m]
};

/// Builds the tables. Throws LimitError if a feed cannot be pointed within the limits (for example Θ = 6°);
/// throws InputError unless Θ is finite and step > 0; needs a linear model (ConfigError otherwise).
FeedTable feed_table(const Subreflector& s, const FeedTableOptions& options = {});

}  // namespace dishmotion::subreflector
