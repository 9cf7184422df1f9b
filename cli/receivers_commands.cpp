// `dishmotion receivers list|import`: thin fronts on the receivers preset and the laser-tracker importer
// (dishmotion::subreflector elevation tracking). mm, deg at this edge; SI below.

#include <fmt/format.h>

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "commands.hpp"
#include "dishmotion/config/receivers_config.hpp"
#include "dishmotion/config/subreflector_config.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/subreflector/elevation_tracking.hpp"
#include "output.hpp"

namespace dishmotion::cli {
namespace {

using nlohmann::ordered_json;
using subreflector::Model;
using subreflector::ReceiverTrack;
using units::Quantity;

constexpr const char* kPoseNames[5] = {"x", "y", "z", "theta_x", "theta_y"};

subreflector::Subreflector load_subreflector(const std::string& path) {
  return path.empty() ? presets::medicina_subreflector()
                      : subreflector::Subreflector(config::load_subreflector_file(path));
}

std::vector<ReceiverTrack> load_receivers(const std::string& path) {
  return path.empty() ? presets::medicina_receivers() : config::load_receivers_file(path);
}

// A polynomial's coefficients c0..c4 in the units of the edge, for JSON.
ordered_json coefficients(const subreflector::Polynomial& p, Quantity q) {
  ordered_json j = ordered_json::array();
  for (double c : subreflector::polynomial_to_display(p, q)) j.push_back(c);
  return j;
}

std::string polynomial_text(const subreflector::Polynomial& p, Quantity q) {
  const auto c = subreflector::polynomial_to_display(p, q);
  return fmt::format("{:+.6g} {:+.6g}·El {:+.6g}·El² {:+.6g}·El³ {:+.6g}·El⁴", c[0], c[1], c[2], c[3], c[4]);
}

int run_list(const std::string& path, bool json, bool laser_tracker) {
  const auto receivers = load_receivers(path);
  if (laser_tracker) {
    fmt::print("{}", subreflector::format_laser_tracker(receivers));
    return kOk;
  }
  if (json) {
    ordered_json j = ordered_json::array();
    for (const auto& r : receivers) {
      ordered_json jr{{"code", r.code},
                      {"feed_position", r.feed_position},
                      {"focus", r.focus},
                      {"description", r.description}};
      ordered_json axes;
      for (std::size_t k = 0; k < r.actuators.size(); ++k)
        axes[r.actuators[k] + "_mm"] = coefficients(r.polynomials[k], Quantity::kLength);
      jr["polynomials_mm_per_deg_n"] = axes;
      j.push_back(jr);
    }
    fmt::print("{}\n", j.dump(2));
    return kOk;
  }
  fmt::print("{:<6} {:<6} {:<10} {}\n", "code", "feed", "focus", "description");
  for (const auto& r : receivers)
    fmt::print("{:<6} {:<6} {:<10} {}\n", r.code, r.feed_position.empty() ? "-" : r.feed_position, r.focus,
               r.description);
  return kOk;
}

struct ImportOptions {
  std::string file, config;
  double el_deg = 45.0;
  std::string model = "exact";
  bool json = false;
};

int run_import(const ImportOptions& o) {
  const subreflector::Subreflector s = load_subreflector(o.config);
  const Model model = o.model == "linear" ? Model::kLinear : Model::kExact;
  const auto feeds = subreflector::load_laser_tracker_file(o.file);
  const double el = units::deg_to_rad(o.el_deg);
  require_within("el", el, Range{0.0, units::kPi / 2}, Quantity::kAngle, "range");
  // Each feed: its polynomials as poses through the model over 0-90°, and its pose at `el`.
  std::vector<subreflector::PosePolynomials> poses;
  for (const auto& f : feeds) {
    poses.push_back(subreflector::to_pose_polynomials(s, model, f, 0.0, units::kPi / 2));
    if (!poses.back().converged) {
      print_error(fmt::format("{}: the forward model did not converge for {} at {:g}°", o.file, f.code,
                              units::rad_to_deg(poses.back().failed_elevation)));
      return kNotConverged;
    }
  }
  std::optional<subreflector::PivotFit> pivot;
  if (feeds.size() >= 2) {
    pivot = subreflector::fit_pivot_distance(s, model, feeds, el);
    if (!pivot->converged) {
      print_error(
          fmt::format("{}: the forward model did not converge for {}", o.file, pivot->failed_receiver));
      return kNotConverged;
    }
  }
  const double D = s.description().focus_distance;
  auto axis_fit_json = [](const std::optional<subreflector::PivotAxisFit>& f) {
    if (!f) return ordered_json(nullptr);
    return ordered_json{{"distance_mm", units::m_to_mm(f->distance)},
                        {"residual_mm", units::m_to_mm(f->residual)},
                        {"uncertainty_mm", units::m_to_mm(f->uncertainty())}};
  };
  if (o.json) {
    ordered_json j{{"file", o.file}, {"model", o.model}, {"el_deg", o.el_deg}};
    j["receivers"] = ordered_json::array();
    for (std::size_t i = 0; i < feeds.size(); ++i) {
      const auto& f = feeds[i];
      const auto& pp = poses[i];
      ordered_json jr{{"code", f.code}};
      ordered_json act, pose, at;
      for (std::size_t k = 0; k < f.actuators.size(); ++k)
        act[f.actuators[k] + "_mm"] = coefficients(f.polynomials[k], Quantity::kLength);
      for (int k = 0; k < 5; ++k) {
        const Quantity q = k < 3 ? Quantity::kLength : Quantity::kAngle;
        const std::string key = std::string(kPoseNames[k]) + (k < 3 ? "_mm" : "_deg");
        pose[key] = coefficients(pp.pose[static_cast<std::size_t>(k)], q);
        at[key] = units::to_display(q, pp.pose[static_cast<std::size_t>(k)](el));
      }
      jr["polynomials_per_deg_n"] = act;
      jr["pose_polynomials_per_deg_n"] = pose;
      jr["position_fit_error_mm"] = units::m_to_mm(pp.position_fit_error);
      jr["angle_fit_error_deg"] = units::rad_to_deg(pp.angle_fit_error);
      jr["pose_at_el"] = at;
      j["receivers"].push_back(jr);
    }
    if (pivot) {
      j["pivot"] = {{"focus_distance_mm", units::m_to_mm(D)},
                    {"joint", axis_fit_json(pivot->joint)},
                    {"theta_x", axis_fit_json(pivot->theta_x)},
                    {"theta_y", axis_fit_json(pivot->theta_y)},
                    {"per_axis_agree", pivot->per_axis_agree()}};
    } else {
      j["pivot"] = nullptr;
    }
    fmt::print("{}\n", j.dump(2));
    return kOk;
  }
  fmt::print("{}: {} feed position(s), through the {} model of {}\n", o.file, feeds.size(), o.model,
             s.name());
  for (std::size_t i = 0; i < feeds.size(); ++i) {
    const auto& f = feeds[i];
    const auto& pp = poses[i];
    fmt::print("\n{} — actuator polynomials [mm, El in deg]:\n", f.code);
    for (std::size_t k = 0; k < f.actuators.size(); ++k)
      fmt::print("  {:<4} {}\n", f.actuators[k], polynomial_text(f.polynomials[k], Quantity::kLength));
    fmt::print("  as poses of O (fit misfit {:.2g} mm, {:.2g} deg):\n", units::m_to_mm(pp.position_fit_error),
               units::rad_to_deg(pp.angle_fit_error));
    for (int k = 0; k < 5; ++k) {
      const Quantity q = k < 3 ? Quantity::kLength : Quantity::kAngle;
      fmt::print("  {:<8} {}   at {:g}°: {:.4f} {}\n", kPoseNames[k],
                 polynomial_text(pp.pose[static_cast<std::size_t>(k)], q), o.el_deg,
                 units::to_display(q, pp.pose[static_cast<std::size_t>(k)](el)), units::display_unit(q));
    }
  }
  if (!pivot) {
    fmt::print("\none feed position: no pivot fit (it needs two)\n");
    return kOk;
  }
  fmt::print("\npivot distance implied by the feeds' differences at {:g}° (the focus is at D = {:.1f} mm):\n",
             o.el_deg, units::m_to_mm(D));
  auto line = [](const char* what, const std::optional<subreflector::PivotAxisFit>& f) {
    if (!f) {
      fmt::print("  {:<26} -  (the feeds do not differ in this tilt)\n", what);
      return;
    }
    fmt::print("  {:<26} {:9.1f} mm ± {:.1f} mm, residual {:.3f} mm\n", what, units::m_to_mm(f->distance),
               units::m_to_mm(f->uncertainty()), units::m_to_mm(f->residual));
  };
  line("both tilts together", pivot->joint);
  line("from θx alone (Δy = D·Δθx)", pivot->theta_x);
  line("from θy alone (Δx = −D·Δθy)", pivot->theta_y);
  if (pivot->per_axis_agree())
    fmt::print("the θx and θy fits agree within their uncertainties: one pivot explains both tilts\n");
  else if (pivot->theta_x && pivot->theta_y)
    fmt::print(
        "the θx and θy fits differ by more than three times their uncertainty: the two tilts do not turn "
        "about "
        "one point — different pivots for the two axes, or feeds placed by measurement rather than by "
        "rotation\n");
  return kOk;
}

}  // namespace

void add_receivers_commands(CLI::App& app, Action& action) {
  CLI::App* sub = app.add_subcommand("receivers", "The receivers and their elevation polynomials");
  sub->require_subcommand(1);
  {
    auto path = std::make_shared<std::string>();
    auto json = std::make_shared<bool>(false), tracker = std::make_shared<bool>(false);
    CLI::App* c =
        sub->add_subcommand("list", "The receivers of a receivers file (default: the Medicina preset)");
    c->add_option("--receivers", *path, "receivers file (TOML; default: the built-in Medicina receivers)")
        ->check(CLI::ExistingFile);
    auto* j =
        c->add_flag("--json", *json, "print JSON: code, feed_position, focus, description, polynomials");
    auto* t = c->add_flag("--laser-tracker", *tracker,
                          "print the Cassegrain feeds in the laser-tracker format (what `import` reads)");
    j->excludes(t);
    c->callback([path, json, tracker, &action] {
      action = [path, json, tracker] { return run_list(*path, *json, *tracker); };
    });
  }
  {
    auto o = std::make_shared<ImportOptions>();
    CLI::App* c = sub->add_subcommand(
        "import",
        "Read a laser-tracker file: its feeds, their polynomials as poses through the model, the pivot");
    c->add_option("file", o->file, "laser-tracker file (DISCOS MedicinaAxisPositions.txt format)")
        ->required();
    c->add_option("--el-deg", o->el_deg, "elevation of the poses shown and of the pivot fit [deg]")
        ->capture_default_str();
    c->add_option("--model", o->model, "linear (report §3) or exact (mechanism as built)")
        ->check(CLI::IsMember({"linear", "exact"}))
        ->capture_default_str();
    c->add_option("--config", o->config,
                  "subreflector configuration (TOML; default: the built-in Medicina preset)")
        ->check(CLI::ExistingFile);
    c->add_flag("--json", o->json, "print JSON: receivers with polynomials and poses, and the pivot fit");
    c->callback([o, &action] { action = [o] { return run_import(*o); }; });
  }
}

}  // namespace dishmotion::cli
