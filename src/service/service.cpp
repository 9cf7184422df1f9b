#include "dishmotion/service/service.hpp"
#include "dishmotion/service/json_text.hpp"

#include <fmt/format.h>
#include <pthread.h>
#include <sched.h>
#include <sys/prctl.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/overloaded.hpp"
#include "dishmotion/version.hpp"
#include "dishmotion/xy/sky_map.hpp"

// GCC 12 reports a false -Wrestrict inside std::string's inlined copies here (GCC bug 105329).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wrestrict"
#endif

namespace dishmotion::service {

using nlohmann::json;

namespace {

double wall_now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// ---- the argument reader: every value checked for its type and range, named in the error ----

class Args {
 public:
  Args(const json& j, std::string command) : j_(j), command_(std::move(command)) {
    if (!j.is_object()) fail("", "args must be a JSON object");
  }
  [[noreturn]] void fail(const std::string& key, const std::string& why) const {
    throw InputError(key.empty() ? fmt::format("{}: {}", command_, why)
                                 : fmt::format("{}: argument '{}' {}", command_, key, why));
  }
  bool has(const std::string& k) const { return j_.contains(k); }
  double number(const std::string& k) const {
    if (!has(k)) fail(k, "is missing");
    const json& v = j_.at(k);
    if (!v.is_number()) fail(k, fmt::format("must be a number, not {}", json_text(v)));
    const double x = v.get<double>();
    if (!std::isfinite(x)) fail(k, "must be finite");
    return x;
  }
  double number_in(const std::string& k, double lo, double hi) const {
    const double x = number(k);
    if (!(x >= lo && x <= hi)) fail(k, fmt::format("= {} is outside [{}, {}]", x, lo, hi));
    return x;
  }
  std::string string(const std::string& k) const {
    if (!has(k)) fail(k, "is missing");
    const json& v = j_.at(k);
    if (!v.is_string()) fail(k, fmt::format("must be a string, not {}", json_text(v)));
    return v.get<std::string>();
  }
  bool boolean(const std::string& k) const {
    if (!has(k)) fail(k, "is missing");
    const json& v = j_.at(k);
    if (!v.is_boolean()) fail(k, fmt::format("must be true or false, not {}", json_text(v)));
    return v.get<bool>();
  }
  void only(std::initializer_list<std::string_view> allowed) const {
    for (const auto& [k, v] : j_.items())
      if (std::find(allowed.begin(), allowed.end(), k) == allowed.end()) {
        std::string list;
        for (std::string_view a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
        fail(k,
             fmt::format("is not an argument of {} (it takes: {})", command_, list.empty() ? "none" : list));
      }
  }
  const json& raw() const { return j_; }

 private:
  const json& j_;
  std::string command_;  // owned: callers pass temporaries ("program_track point 3")
};

// "AX_mm" → the axis index, −1 when the key is not an axis with its unit.
int axis_key(const std::string& key, const operations::Positioner& p) {
  if (key.size() < 4 || key.compare(key.size() - 3, 3, "_mm") != 0) return -1;
  return p.find_axis(key.substr(0, key.size() - 3));
}

// A virtual axis's key with its unit ("x_mm", …, "theta_y_deg") → its index and the factor to SI; −1 for
// none.
int virtual_key(const std::string& key, double& to_si) {
  static const std::pair<std::string_view, double> keys[] = {{"x_mm", 1e-3},
                                                             {"y_mm", 1e-3},
                                                             {"z_mm", 1e-3},
                                                             {"theta_x_deg", units::kPi / 180},
                                                             {"theta_y_deg", units::kPi / 180}};
  for (int k = 0; k < kVirtualAxes; ++k)
    if (key == keys[k].first) {
      to_si = keys[k].second;
      return k;
    }
  return -1;
}
// A virtual axis by name ("x", …, "theta_y"); −1 for none.
int virtual_named(const std::string& name) {
  for (int k = 0; k < kVirtualAxes; ++k)
    if (name == subreflector::dof_name(virtual_dof(k))) return k;
  return -1;
}

const std::map<std::string, CommandKind>& command_names() {
  static const std::map<std::string, CommandKind> m = [] {
    std::map<std::string, CommandKind> out;
    for (int k = 0; k <= static_cast<int>(CommandKind::kTrack); ++k)
      out[std::string(to_string(static_cast<CommandKind>(k)))] = static_cast<CommandKind>(k);
    out["stow"] = CommandKind::kPark;
    return out;
  }();
  return m;
}

// The names of the fault and warning bits, in the order the status and the samples list them.
using BitNames = std::vector<std::pair<std::uint32_t, std::string>>;
const BitNames& fault_names() {
  static const BitNames names = [] {
    BitNames v;
    for (int k = 0; k < kFaultKinds; ++k)
      v.emplace_back(1U << k, std::string(to_string(static_cast<FaultKind>(k))));
    v.emplace_back(kFaultFollowingError, "following_error");
    v.emplace_back(kFaultInterlock, "interlock");
    v.emplace_back(kFaultLimitSwitch, "final_limit_switch");
    return v;
  }();
  return names;
}
const BitNames& warning_names() {
  static const BitNames names = {{kWarnElevationStale, "elevation_stale"},
                                 {kWarnQueueFull, "record_queue_full"},
                                 {kWarnTrackUnderrun, "program_track_underrun"},
                                 {kWarnTrackOutOfStroke, "tracking_out_of_stroke"},
                                 {kWarnStore, "store"}};
  return names;
}

}  // namespace

namespace {

// Reads one command's arguments into its Command: one function per family of commands (the cases of
// parse_command's switch), each with the argument reader, the positioner and the command being built.
struct Reader {
  const Args& a;
  const json& aj;
  const operations::Positioner& p;
  const std::string& name;

  int axis_named(const std::string& key) const {
    const std::string n = a.string(key);
    const int i = p.find_axis(n);
    if (i < 0) {
      std::string list;
      for (const auto& ax : p.axes()) list += (list.empty() ? "" : ", ") + ax.name;
      a.fail(key, fmt::format("= '{}' is not an axis (axes: {})", n, list));
    }
    return i;
  }
  std::string receiver_named(const std::string& key) const {
    const std::string code = a.string(key);
    try {
      return p.receiver(code).code;
    } catch (const InputError& e) {
      a.fail(key, e.what());
    }
  }
  cmd::Move move() const {
    cmd::Move c;
    subreflector::Pose pose;
    bool any_pose = false;
    for (const auto& [k, v] : aj.items()) {
      if (k == "start_utc") {
        c.start_time = a.number("start_utc");
        continue;
      }
      const int i = axis_key(k, p);
      if (i >= 0) {
        c.targets.emplace_back(i, units::mm_to_m(a.number(k)));
      } else if (k == "x_mm" || k == "y_mm" || k == "z_mm") {
        const double m = units::mm_to_m(a.number(k));
        (k == "x_mm" ? pose.x : k == "y_mm" ? pose.y : pose.z) = m;
        any_pose = true;
      } else if (k == "theta_x_deg" || k == "theta_y_deg") {
        (k == "theta_x_deg" ? pose.theta_x : pose.theta_y) = units::deg_to_rad(a.number(k));
        any_pose = true;
      } else {
        a.fail(k,
               "is neither an axis with its unit (AX_mm, …) nor a pose coordinate (x_mm, y_mm, z_mm, "
               "theta_x_deg, theta_y_deg)");
      }
    }
    if (any_pose) c.pose = pose;
    if (c.targets.empty() && !any_pose)
      a.fail("", "move needs axis positions (AX_mm, …) or a pose (x_mm, …)");
    return c;
  }

  bool system_offsets() const {  // the offsets' kind
    const std::string kind = a.string("kind");
    if (kind != "user" && kind != "system")
      a.fail("kind", fmt::format("= '{}' must be user or system", kind));
    return kind == "system";
  }
  cmd::ClearOffset clear_offset() const {
    cmd::ClearOffset c;
    c.system = system_offsets();
    a.only({"kind", "axis"});
    const std::string ax = a.has("axis") ? a.string("axis") : "ALL";
    if (p.has_subreflector() && (c.virtual_axis = virtual_named(ax)) >= 0) return c;
    c.axis = ax == "ALL" ? -1 : axis_named("axis");
    return c;
  }
  cmd::SetOffset set_offset() const {
    cmd::SetOffset c;
    c.system = system_offsets();
    for (const auto& [k, v] : aj.items()) {
      if (k == "kind") continue;
      double to_si = 1.0;
      const int i = axis_key(k, p);
      const int vk = p.has_subreflector() ? virtual_key(k, to_si) : -1;
      if (i >= 0) {
        c.axes.emplace_back(i, units::mm_to_m(a.number_in(k, -100.0, 100.0)));
      } else if (vk >= 0) {
        const double lim = subreflector::is_angle(virtual_dof(vk)) ? 5.0 : 100.0;  // [deg], [mm]
        c.virtual_axes.emplace_back(vk, to_si * a.number_in(k, -lim, lim));
      } else {
        a.fail(k, p.has_subreflector()
                      ? "is neither an axis with its unit (AX_mm, …) nor a virtual axis (x_mm, y_mm, z_mm, "
                        "theta_x_deg, theta_y_deg)"
                      : "is not an axis with its unit (X_mm, Y_mm)");
      }
    }
    if (c.axes.empty() && c.virtual_axes.empty())
      a.fail("", "set_offset needs at least one <axis>_mm or virtual axis (x_mm, …, theta_y_deg)");
    return c;
  }

  cmd::BeamSwitch beam_switch() const {
    cmd::BeamSwitch c;
    a.only({"throw_deg", "about", "dwell_s", "cycles"});
    c.throw_angle = units::deg_to_rad(a.number_in("throw_deg", 1e-6, 5.0));
    c.dwell = a.number_in("dwell_s", 0.0, 3600.0);
    c.cycles = static_cast<int>(a.number_in("cycles", 1, 10000));
    if (a.number("cycles") != c.cycles) a.fail("cycles", "must be a whole number");
    const std::string about = a.has("about") ? a.string("about") : "x";
    if (about != "x" && about != "y") a.fail("about", fmt::format("= '{}' must be x or y", about));
    c.about = about[0];
    return c;
  }

  cmd::FocusChange focus_change() const {
    cmd::FocusChange c;
    // To a receiver (at the elevation), or to positions of the focus's own axes (`<axis>_mm`: the MSCU's
    // set positions; no elevation needed).
    for (const auto& [k, v] : aj.items()) {
      if (k == "to" || k == "receiver") continue;
      const int i = axis_key(k, p);
      if (i < 0) a.fail(k, "is not an argument of focus_change (it takes: to, receiver, or <axis>_mm)");
      c.positions.emplace_back(i, units::mm_to_m(a.number(k)));
    }
    const std::string to = a.string("to");
    if (to != "primary" && to != "secondary")
      a.fail("to", fmt::format("= '{}' must be primary or secondary", to));
    c.to = to == "primary" ? operations::Focus::kPrimary : operations::Focus::kSecondary;
    if (a.has("receiver")) c.receiver = receiver_named("receiver");
    if (a.has("receiver") && !c.positions.empty())
      a.fail("receiver", "and axis positions exclude each other: a receiver's positions are its own");
    return c;
  }

  cmd::Scan scan() const {
    cmd::Scan c;
    a.only({"axis", "range_mm", "range_deg", "duration_s", "start_utc"});
    const int vk = p.has_subreflector() && a.has("axis") ? virtual_named(a.string("axis")) : -1;
    if (vk >= 0) {  // a virtual axis: a pose coordinate, in mm (x, y, z) or degrees (theta_x, theta_y)
      c.virtual_axis = vk;
      const bool angle = subreflector::is_angle(virtual_dof(vk));
      if (a.has(angle ? "range_mm" : "range_deg"))
        a.fail(angle ? "range_mm" : "range_deg",
               fmt::format("does not go with the virtual axis {}: give {}",
                           subreflector::dof_name(virtual_dof(vk)), angle ? "range_deg" : "range_mm"));
      c.range = angle ? units::deg_to_rad(a.number_in("range_deg", 1e-6, 5.0))
                      : units::mm_to_m(a.number_in("range_mm", 1e-3, 1000.0));
    } else {
      c.axis = axis_named("axis");
      if (a.has("range_deg"))
        a.fail("range_deg", "is for a virtual rotation (theta_x, theta_y): give range_mm");
      c.range = units::mm_to_m(a.number_in("range_mm", 1e-3, 1000.0));
    }
    c.duration = a.number_in("duration_s", 0.1, 3600.0);
    if (a.has("start_utc")) c.start_time = a.number("start_utc");
    return c;
  }

  cmd::Configure configure() const {
    cmd::Configure c;
    for (const auto& [k, v] : aj.items()) {
      const int i = p.find_axis(k);
      if (i < 0) a.fail(k, "is not an axis");
      const Args b(v, name + " " + k);
      b.only({"speed_mm_s", "acceleration_mm_s2"});
      const motion::Limits& cur = p.axes()[static_cast<std::size_t>(i)].limits;
      motion::Limits l = cur;
      if (b.has("speed_mm_s")) l.velocity = units::mm_to_m(b.number("speed_mm_s"));
      if (b.has("acceleration_mm_s2")) l.acceleration = units::mm_to_m(b.number("acceleration_mm_s2"));
      c.limits.emplace_back(i, l);
    }
    if (c.limits.empty())
      a.fail("", "configure needs {\"<axis>\": {\"speed_mm_s\", \"acceleration_mm_s2\"}}");
    return c;
  }

  cmd::ProgramTrack program_track() const {
    cmd::ProgramTrack c;
    a.only({"points"});
    if (!aj.contains("points") || !aj["points"].is_array() || aj["points"].empty())
      a.fail("points", "must be a non-empty array of {\"utc\": seconds since 1970, \"<axis>_mm\": …}");
    if (aj["points"].size() > static_cast<std::size_t>(kMaxTrackPoints))
      a.fail("points",
             fmt::format("has {} points, at most {} a request", aj["points"].size(), kMaxTrackPoints));
    for (std::size_t k = 0; k < aj["points"].size(); ++k) {
      const Args q(aj["points"][k], fmt::format("{} point {}", name, k));
      TrackPoint t;
      t.time = q.number("utc");
      // A point gives axis positions (AX_mm, …) or the mirror's pose (x_mm, y_mm, z_mm, theta_x_deg,
      // theta_y_deg: all five), which the subreflector's exact inverse turns into its actuators' positions.
      subreflector::Pose po;
      int pose_keys = 0;
      for (const auto& [key, v] : aj["points"][k].items()) {
        if (key == "utc") continue;
        double to_si = 1.0;
        const int vk = p.has_subreflector() ? virtual_key(key, to_si) : -1;
        if (vk >= 0) {
          po[virtual_dof(vk)] = to_si * q.number(key);
          ++pose_keys;
          continue;
        }
        const int i = axis_key(key, p);
        if (i < 0) q.fail(key, "is not an axis with its unit (AX_mm, …) nor a pose coordinate (x_mm, …)");
        t.position[static_cast<std::size_t>(i)] = units::mm_to_m(q.number(key));
        t.mask |= 1U << i;
      }
      if (pose_keys > 0) {
        if (pose_keys != kVirtualAxes)
          q.fail("", "a pose point needs all of x_mm, y_mm, z_mm, theta_x_deg and theta_y_deg");
        const subreflector::Subreflector& sr = p.subreflector();
        subreflector::ActuatorVector r;
        try {
          r = sr.inverse(po);
        } catch (const Error& e) {
          q.fail("", fmt::format("its pose is out of reach: {}", e.what()));
        }
        for (int j = 0; j < sr.axis_count(); ++j) {
          const int i = p.subreflector_axis(j);
          if ((t.mask >> i) & 1U)
            q.fail(p.axes()[static_cast<std::size_t>(i)].name + "_mm",
                   "is set by the point's pose as well");
          t.position[static_cast<std::size_t>(i)] = r[j];
          t.mask |= 1U << i;
        }
      }
      if (!t.mask) q.fail("", "names no axis");
      c.points.push_back(t);
    }
    return c;
  }

  cmd::SimulateFault simulate_fault() const {
    cmd::SimulateFault c;
    a.only({"axis", "kind", "on"});
    const std::string kind = a.string("kind");
    if (!parse_fault_kind(kind, c.fault))
      a.fail("kind",
             fmt::format("= '{}' is not a fault (drive_fault, encoder_freeze, overtemperature, stuck, "
                         "prelimit, emergency_stop, link_loss)",
                         kind));
    c.on = a.has("on") ? a.boolean("on") : true;
    c.axis = a.has("axis") ? (a.string("axis") == "ALL" ? -1 : axis_named("axis")) : -1;
    if (c.fault != FaultKind::kEmergencyStop && c.axis < 0 && !a.has("axis")) a.fail("axis", "is missing");
    return c;
  }

  cmd::Point point() const {
    a.only({"az_deg", "el_deg"});
    cmd::Point c;
    c.azimuth = units::deg_to_rad(a.number_in("az_deg", -360.0, 360.0));
    if (c.azimuth < 0) c.azimuth += 2 * units::kPi;
    c.elevation = units::deg_to_rad(a.number_in("el_deg", -90.0, 90.0));
    return c;
  }

  cmd::Track track() const {
    a.only({"ra_deg", "dec_deg", "duration_s"});
    cmd::Track c;
    c.ra = units::deg_to_rad(a.number_in("ra_deg", 0.0, 360.0));
    if (c.ra >= 2 * units::kPi) c.ra -= 2 * units::kPi;
    c.dec = units::deg_to_rad(a.number_in("dec_deg", -90.0, 90.0));
    if (a.has("duration_s")) c.duration = a.number_in("duration_s", 1.0, 86400.0);
    return c;
  }

  // The command of kind `k`, its arguments read by its own function.
  Command read(CommandKind k) const {
    switch (k) {
      case CommandKind::kEnable:
      case CommandKind::kDisable:
      case CommandKind::kStandby:
      case CommandKind::kReset:
      case CommandKind::kPark:
      case CommandKind::kStop:
        a.only({});
        return Command::of(k);
      case CommandKind::kSetup:
        a.only({"receiver"});
        return cmd::Setup{receiver_named("receiver")};
      case CommandKind::kSetElevation:
        a.only({"elevation_deg"});
        return cmd::SetElevation{units::deg_to_rad(a.number_in("elevation_deg", 0.0, 90.0))};
      case CommandKind::kElevationTracking:
        a.only({"on"});
        return cmd::ElevationTracking{a.boolean("on")};
      case CommandKind::kMove:
        return move();
      case CommandKind::kSetOffset:
        return set_offset();
      case CommandKind::kClearOffset:
        return clear_offset();
      case CommandKind::kBeamSwitch:
        return beam_switch();
      case CommandKind::kFocusChange:
        return focus_change();
      case CommandKind::kScan:
        return scan();
      case CommandKind::kConfigure:
        return configure();
      case CommandKind::kPoint:
        return point();
      case CommandKind::kTrack:
        return track();
      case CommandKind::kProgramTrack:
        return program_track();
      case CommandKind::kSimulateFault:
        return simulate_fault();
    }
    a.fail("", "is not a command");
  }
};

}  // namespace

Command parse_command(const json& request, const operations::Positioner& p) {
  if (!request.is_object())
    throw InputError("the request must be a JSON object {\"command\": …, \"args\": {…}}");
  for (const auto& [k, v] : request.items())
    if (k != "command" && k != "args")
      throw InputError(fmt::format("unknown key '{}' in the request (it takes \"command\" and \"args\")", k));
  if (!request.contains("command") || !request["command"].is_string())
    throw InputError("the request needs \"command\": a string");
  const std::string name = request["command"].get<std::string>();
  const auto it = command_names().find(name);
  if (it == command_names().end()) {
    std::string list;
    for (const auto& [n, k] : command_names()) list += (list.empty() ? "" : ", ") + n;
    throw InputError(fmt::format("unknown command '{}' (commands: {})", name, list));
  }
  static const json kEmpty = json::object();
  const json& aj = request.contains("args") ? request["args"] : kEmpty;
  const Args a(aj, name);
  const CommandKind kind = it->second;
  // A command the positioner does not have is refused here, as an unknown one (the controller refuses it
  // too).
  const bool xy = p.xy_mount() != nullptr;
  if (xy && subreflector_only(kind))
    throw InputError(
        fmt::format("{} is a subreflector positioner's command; '{}' is an XY mount (its motion "
                    "commands: point, track, move X_mm/Y_mm, scan, program_track, park, stop)",
                    name, p.description().name));
  if (!xy && xy_only(kind))
    throw InputError(fmt::format("{} is an XY mount's command; '{}' is a subreflector positioner", name,
                                 p.description().name));
  return Reader{a, aj, p, name}.read(kind);
}

json args_json(const Command& c, const operations::Positioner& p) {
  json a = json::object();
  auto axis = [&](int i) { return p.axes()[static_cast<std::size_t>(i)].name; };
  auto virtual_name = [](int k) { return std::string(subreflector::dof_name(virtual_dof(k))); };
  // A virtual axis's key with its unit and its value in that unit (the inverse of virtual_key).
  auto virtual_value = [&](json& out, int k, double si) {
    const bool angle = subreflector::is_angle(virtual_dof(k));
    out[virtual_name(k) + (angle ? "_deg" : "_mm")] = angle ? units::rad_to_deg(si) : units::m_to_mm(si);
  };
  auto axes_mm = [&](const cmd::AxisValues& v) {
    for (const auto& [i, x] : v) a[axis(i) + "_mm"] = units::m_to_mm(x);
  };
  auto kind = [&](bool system) { a["kind"] = system ? "system" : "user"; };
  std::visit(Overloaded{
                 [](const cmd::Enable&) {}, [](const cmd::Disable&) {}, [](const cmd::Standby&) {},
                 [](const cmd::Reset&) {}, [](const cmd::Park&) {}, [](const cmd::Stop&) {},
                 [&](const cmd::Setup& x) { a["receiver"] = x.receiver; },
                 [&](const cmd::SetElevation& x) { a["elevation_deg"] = units::rad_to_deg(x.elevation); },
                 [&](const cmd::ElevationTracking& x) { a["on"] = x.on; },
                 [&](const cmd::Move& x) {
                   axes_mm(x.targets);
                   if (x.pose)
                     for (int k = 0; k < kVirtualAxes; ++k) virtual_value(a, k, (*x.pose)[virtual_dof(k)]);
                   if (x.start_time != 0.0) a["start_utc"] = x.start_time;
                 },
                 [&](const cmd::SetOffset& x) {
                   kind(x.system);
                   axes_mm(x.axes);
                   for (const auto& [k, v] : x.virtual_axes) virtual_value(a, k, v);
                 },
                 [&](const cmd::ClearOffset& x) {
                   kind(x.system);
                   a["axis"] = x.virtual_axis >= 0 ? virtual_name(x.virtual_axis)
                               : x.axis < 0        ? "ALL"
                                                   : axis(x.axis);
                 },
                 [&](const cmd::BeamSwitch& x) {
                   a = {{"throw_deg", units::rad_to_deg(x.throw_angle)},
                        {"about", std::string(1, x.about)},
                        {"dwell_s", x.dwell},
                        {"cycles", x.cycles}};
                 },
                 [&](const cmd::FocusChange& x) {
                   a["to"] = x.to == operations::Focus::kPrimary ? "primary" : "secondary";
                   if (!x.receiver.empty()) a["receiver"] = x.receiver;
                   axes_mm(x.positions);
                 },
                 [&](const cmd::Scan& x) {
                   const bool angle = x.virtual_axis >= 0 && subreflector::is_angle(virtual_dof(x.virtual_axis));
                   a["axis"] = x.virtual_axis >= 0 ? virtual_name(x.virtual_axis) : axis(x.axis);
                   a[angle ? "range_deg" : "range_mm"] =
                       angle ? units::rad_to_deg(x.range) : units::m_to_mm(x.range);
                   a["duration_s"] = x.duration;
                   if (x.start_time != 0.0) a["start_utc"] = x.start_time;
                 },
                 [&](const cmd::Configure& x) {
                   for (const auto& [i, l] : x.limits)
                     a[axis(i)] = {{"speed_mm_s", units::m_to_mm(l.velocity)},
                                   {"acceleration_mm_s2", units::m_to_mm(l.acceleration)}};
                 },
                 [&](const cmd::SimulateFault& x) {
                   a = {{"axis", x.axis < 0 ? std::string("ALL") : axis(x.axis)},
                        {"kind", std::string(to_string(x.fault))},
                        {"on", x.on}};
                 },
                 [&](const cmd::ProgramTrack& x) {
                   json points = json::array();
                   for (const TrackPoint& q : x.points) {
                     json j = {{"utc", q.time}};
                     for (int i = 0; i < static_cast<int>(p.axes().size()); ++i)
                       if ((q.mask >> i) & 1U)
                         j[axis(i) + "_mm"] = units::m_to_mm(q.position[static_cast<std::size_t>(i)]);
                     points.push_back(std::move(j));
                   }
                   a["points"] = std::move(points);
                 },
                 [&](const cmd::Point& x) {
                   a = {{"az_deg", units::rad_to_deg(x.azimuth)}, {"el_deg", units::rad_to_deg(x.elevation)}};
                 },
                 [&](const cmd::Track& x) {
                   a = {{"ra_deg", units::rad_to_deg(x.ra)}, {"dec_deg", units::rad_to_deg(x.dec)}};
                   if (x.duration > 0) a["duration_s"] = x.duration;
                 },
             },
             c.args());
  return a;
}

json limit_switches_json(const LimitSwitches& l) {
  json ls = json::array();
  if (l.prelimit_negative) ls.push_back("prelimit_negative");
  if (l.prelimit_positive) ls.push_back("prelimit_positive");
  if (l.final_negative) ls.push_back("final_negative");
  if (l.final_positive) ls.push_back("final_positive");
  return ls;
}

MountDirection mount_direction(const std::array<AxisStatus, kMaxAxes>& axis, const operations::Positioner& p,
                               std::string* why) {
  MountDirection d;
  const xy::XyMount* m = p.xy_mount();
  if (!m) {
    if (why) *why = "not an XY mount";
    return d;
  }
  auto sky = [&](double x, double y) -> std::optional<xy::XyMount::Sky> {
    try {
      return m->forward(x, y);
    } catch (const Error& e) {
      if (why) *why = e.what();
      return std::nullopt;
    }
  };
  d.actual = sky(axis[0].actual, axis[1].actual);
  d.demand = sky(axis[0].demand, axis[1].demand);
  return d;
}

// The pose the actual readings give: an XY mount's direction (and the demanded one), a subreflector's pose
// (the forward model); null where it does not exist or converge.
// `why`, when given, receives why the pose is null (empty when it is not).
json pose_json(const std::array<AxisStatus, kMaxAxes>& axis, const operations::Positioner& p,
               std::string* why = nullptr) {
  json pose = nullptr;
  auto unknown = [&](const std::string& reason) {
    if (why) *why = reason;
  };
  if (p.xy_mount()) {
    auto sky = [](const xy::XyMount::Sky& d) -> json {
      return {{"azimuth_deg", units::rad_to_deg(d.azimuth)}, {"elevation_deg", units::rad_to_deg(d.elevation)}};
    };
    std::string reason;
    const MountDirection d = mount_direction(axis, p, &reason);
    if (d.actual) {
      pose = sky(*d.actual);
      if (d.demand) {
        pose["demand_azimuth_deg"] = units::rad_to_deg(d.demand->azimuth);
        pose["demand_elevation_deg"] = units::rad_to_deg(d.demand->elevation);
      }
    } else {
      unknown(reason);
    }
  } else {
    // The mirror's pose from the actual readings (the forward model; null when it does not converge).
    const subreflector::Subreflector& sr = p.subreflector();
    subreflector::ActuatorVector r(sr.axis_count());
    for (int k = 0; k < sr.axis_count(); ++k)
      r[k] = axis[static_cast<std::size_t>(p.subreflector_axis(k))].actual;
    // At the primary focus the mirror is parked, outside the limits its pose is defined in: say so.
    operations::AxisPositions actual;
    for (std::size_t i = 0; i < p.axes().size(); ++i) actual.push_back(axis[i].actual);
    const std::string parked = p.at_primary(actual) ? "subreflector parked (the primary focus is in use): " : "";
    try {
      const subreflector::ForwardSolution f = sr.forward(r);
      if (!f.converged)
        unknown(parked + fmt::format("the forward model did not converge ({} iterations, residual {:.3g} mm)",
                                     f.iterations, units::m_to_mm(f.residual)));
      if (f.converged)
        pose = {{"x_mm", units::m_to_mm(f.pose.x)},
                {"y_mm", units::m_to_mm(f.pose.y)},
                {"z_mm", units::m_to_mm(f.pose.z)},
                {"theta_x_deg", units::rad_to_deg(f.pose.theta_x)},
                {"theta_y_deg", units::rad_to_deg(f.pose.theta_y)}};
    } catch (const Error& e) {
      unknown(parked + e.what());  // outside the pose limits, or a length outside its triangle
    }
  }
  return pose;
}

json status_json(const Status& s, const operations::Positioner& p) {
  json axes = json::array(), offsets = json::object(), faults = json::array(), warnings = json::array();
  for (int i = 0; i < s.axes; ++i) {
    const AxisStatus& a = s.axis[static_cast<std::size_t>(i)];
    const std::string& n = p.axes()[static_cast<std::size_t>(i)].name;
    axes.push_back({{"name", n},
                    {"demand_mm", units::m_to_mm(a.demand)},
                    {"actual_mm", units::m_to_mm(a.actual)},
                    {"error_mm", units::m_to_mm(a.error)},
                    {"speed_mm_s", units::m_to_mm(a.speed)},
                    {"current_a", a.current},
                    {"torque_nm", a.torque},
                    {"winding_temperature_c", units::kelvin_to_celsius(a.temperature)},
                    {"limit_switches", limit_switches_json(a.limits)},
                    {"drive_status", to_string(a.drive)}});
    if (a.user_offset != 0 || a.system_offset != 0)
      offsets[n] = {{"user_mm", units::m_to_mm(a.user_offset)},
                    {"system_mm", units::m_to_mm(a.system_offset)}};
  }
  // The virtual-axis offsets as set (their axis offsets are in the axes' entries above).
  for (int kind = 0; kind < 2; ++kind) {
    const auto& v = kind ? s.virtual_system : s.virtual_user;
    for (int k = 0; k < kVirtualAxes; ++k) {
      if (v[static_cast<std::size_t>(k)] == 0) continue;
      const bool angle = subreflector::is_angle(virtual_dof(k));
      const std::string key =
          fmt::format("{}_{}", subreflector::dof_name(virtual_dof(k)), angle ? "deg" : "mm");
      const double value = angle ? units::rad_to_deg(v[static_cast<std::size_t>(k)])
                                 : units::m_to_mm(v[static_cast<std::size_t>(k)]);
      offsets["virtual"][kind ? "system" : "user"][key] = value;
    }
  }
  // Each fault and warning by name, and in *_details with its axis and the text (value and limit) of the
  // event that set it.
  json fault_details = json::array(), warning_details = json::array();
  auto detail = [&](json& list, const Note& n, const std::string& name) {
    list.push_back(
        {{"name", name},
         {"axis", n.axis >= 0 && n.axis < s.axes ? json(p.axes()[static_cast<std::size_t>(n.axis)].name)
                                                 : json(nullptr)},
         {"text", n.text}});
  };
  for (const auto& [bit, name] : fault_names()) {
    if (!(s.faults & bit)) continue;
    faults.push_back(name);
    detail(fault_details, s.fault_note[static_cast<std::size_t>(std::countr_zero(bit))], name);
  }
  for (const auto& [bit, name] : warning_names()) {
    if (!(s.warnings & bit)) continue;
    warnings.push_back(name);
    detail(warning_details, s.warning_note[static_cast<std::size_t>(std::countr_zero(bit))], name);
  }
  std::string pose_reason;
  const json pose = pose_json(s.axis, p, &pose_reason);
  return {{"time", s.time},
          {"summary_state", to_string(s.summary)},
          {"motion_state", to_string(s.motion)},
          {"receiver", s.receiver[0] && s.receiver[0] != '-' ? json(s.receiver) : json(nullptr)},
          {"elevation_deg", s.elevation_known ? json(units::rad_to_deg(s.elevation)) : json(nullptr)},
          {"elevation_tracking", s.elevation_tracking},
          {"moving", s.moving},
          {"active_command", s.active_command ? json(s.active_command) : json(nullptr)},
          {"axes", axes},
          {"pose", pose},
          {"pose_reason", pose.is_null() ? json(pose_reason) : json(nullptr)},
          {"offsets", offsets},
          {"faults", faults},
          {"fault_details", fault_details},
          {"warnings", warnings},
          {"warning_details", warning_details},
          {"guard_refusals", s.guard_refusals},
          {"estop_input", s.estop_input}};
}

json sample_json(const Sample& q, const operations::Positioner& p) {
  json faults = json::array(), warnings = json::array();
  for (const auto& [bit, name] : fault_names())
    if (q.faults & bit) faults.push_back(name);
  for (const auto& [bit, name] : warning_names())
    if (q.warnings & bit) warnings.push_back(name);
  json axes = json::array();
  for (int i = 0; i < q.axes; ++i) {
    const AxisStatus& a = q.axis[static_cast<std::size_t>(i)];
    axes.push_back({{"name", p.axes()[static_cast<std::size_t>(i)].name},
                    {"demand_mm", units::m_to_mm(a.demand)},
                    {"actual_mm", units::m_to_mm(a.actual)},
                    {"error_mm", units::m_to_mm(a.error)},
                    {"speed_mm_s", units::m_to_mm(a.speed)},
                    {"current_a", a.current},
                    {"winding_temperature_c", units::kelvin_to_celsius(a.temperature)},
                    {"limit_switches", limit_switches_json(a.limits)},
                    {"drive_status", to_string(a.drive)}});
  }
  std::string pose_reason;
  const json pose = pose_json(q.axis, p, &pose_reason);
  return {{"type", "sample"},
          {"time", q.time},
          {"summary_state", to_string(q.summary)},
          {"motion_state", to_string(q.motion)},
          {"elevation_deg", std::isnan(q.elevation) ? json(nullptr) : json(units::rad_to_deg(q.elevation))},
          {"axes", axes},
          {"pose", pose},
          {"pose_reason", pose.is_null() ? json(pose_reason) : json(nullptr)},
          {"faults", faults},
          {"warnings", warnings}};
}

// ---- the service --------------------------------------------------------------------------------------

operations::Positioner service_positioner(const ServiceConfig& c) {
  if (c.preset != "medicina" && c.preset != "rpa")
    throw InputError(fmt::format("unknown preset '{}' (presets: medicina, rpa)", c.preset));
  if (c.preset == "rpa") {
    if (!c.files.positioner.empty() || !c.files.subreflector.empty() || !c.files.receivers.empty() ||
        !c.files.drives.empty())
      throw InputError("the rpa preset takes no positioner, subreflector, receivers or drives files");
    return presets::rpa_positioner();
  }
  return presets::positioner(c.files);
}

namespace {
// Where simulated drives start: each axis at its last recorded position (last_positions()), or at rest
// below the secondary when the record has none for it or it lies outside the axis's stroke now (the
// configuration changed), said on stderr.
std::vector<double> simulated_start(const operations::Positioner& p, const std::map<std::string, double>& last) {
  std::vector<double> start = p.rest_at_secondary();
  for (std::size_t i = 0; i < p.axes().size(); ++i) {
    const operations::Axis& a = p.axes()[i];
    const auto it = last.find(a.name);
    if (it == last.end()) continue;
    if (std::isfinite(it->second) && it->second >= a.stroke.lower && it->second <= a.stroke.upper) {
      start[i] = it->second;
    } else {
      fmt::print(stderr,
                 "dishmotiond: {}: the record's last position {:.3f} mm is outside the stroke [{:.3f}, {:.3f}] mm: "
                 "the simulated axis starts at {:.3f} mm\n",
                 a.name, units::m_to_mm(it->second), units::m_to_mm(a.stroke.lower), units::m_to_mm(a.stroke.upper),
                 units::m_to_mm(start[i]));
    }
  }
  return start;
}
}  // namespace

Service::Service(ServiceConfig c) : c_(std::move(c)) {
  if (!(c_.time_scale >= 1.0 && c_.time_scale <= 1000.0))
    throw InputError(fmt::format("time scale {} is outside [1, 1000]", c_.time_scale));
  t0_real_ = wall_now();
  t0_sim_ = c_.start_time > 0 ? c_.start_time : t0_real_;
  sim_now_ = t0_sim_;
  operations::Positioner positioner = service_positioner(c_);
  if (c_.controller.site.name.empty()) c_.controller.site = presets::site(c_.preset == "rpa" ? "hcro" : "medicina");
  // Everything of the configuration checked before anything is made on the disk.
  std::unique_ptr<Hardware> hw = c_.drives ? c_.drives(positioner, t0_sim_) : nullptr;
  if (c_.time_scale != 1.0 && hw && !hw->simulation())
    throw InputError("a time scale other than 1 needs simulated drives");
  // The state directory its owner's alone (the token, the record): 0700, made so when it exists already.
  std::filesystem::create_directories(c_.state_dir);
  std::filesystem::permissions(c_.state_dir, std::filesystem::perms::owner_all, std::filesystem::perm_options::replace);
  lock_state_dir();
  try {
    store_ = std::make_unique<SqliteStore>((std::filesystem::path(c_.state_dir) / "record.sqlite").string());
    // Simulated drives resume where the record left them, as real ones are found where they stopped.
    if (!hw)
      hw = std::make_unique<SimulatedHardware>(positioner, simulated_start(positioner, store_->last_positions()),
                                               c_.controller.ambient, t0_sim_);
    controller_ = std::make_unique<Controller>(std::move(positioner), c_.controller, t0_sim_, std::move(hw));
  } catch (...) {
    // The destructor does not run for a constructor that throws: the lock released here.
    store_.reset();
    ::close(lock_fd_);
    lock_fd_ = -1;
    throw;
  }
  for (const auto& a : controller_->positioner().axes()) axis_names_.push_back(a.name);
  late_.reset(new float[kTimingRing]);
  compute_.reset(new float[kTimingRing]);
}

Service::~Service() {
  (void)stop();
  background_.reset();
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the lock
}

void Service::lock_state_dir() {
  // One service per state directory: an exclusive lock on <state dir>/lock (flock: released by the kernel
  // when the process dies, so a kill -9 leaves no stale lock), the holder's pid written in it.
  const std::string path = (std::filesystem::path(c_.state_dir) / "lock").string();
  lock_fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (lock_fd_ < 0) throw InputError(fmt::format("{}: cannot open the lock: {}", path, std::strerror(errno)));
  if (::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
    char pid[32] = {};
    const ssize_t n = ::pread(lock_fd_, pid, sizeof pid - 1, 0);
    ::close(lock_fd_);
    lock_fd_ = -1;
    std::string holder(pid, n > 0 ? static_cast<std::size_t>(n) : 0);
    while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
    throw InputError(fmt::format("state directory {} is in use by another dishmotiond (pid {}): one service "
                                 "per state directory",
                                 c_.state_dir, holder.empty() ? "unknown" : holder));
  }
  const std::string me = fmt::format("{}\n", ::getpid());
  if (::ftruncate(lock_fd_, 0) != 0 || ::pwrite(lock_fd_, me.data(), me.size(), 0) != static_cast<ssize_t>(me.size()))
    throw InputError(fmt::format("{}: cannot write the lock: {}", path, std::strerror(errno)));
}

double Service::now() const { return sim_now_.load(); }

void Service::start() {
  if (running_.exchange(true)) return;
  loop_thread_ = std::thread([this] { loop(); });
  recorder_thread_ = std::thread([this] { recorder(); });
}

void Service::loop() {
  using clock = std::chrono::steady_clock;
  // Real-time measures where the system allows them: the least timer slack (the kernel's default 50 µs is
  // late by itself), SCHED_FIFO when the process may (root or CAP_SYS_NICE; otherwise the loop runs at normal
  // priority and says so once), and the end of each wait spent spinning rather than sleeping (300 µs, or a
  // quarter of the period: this machine's sleeps overshoot by ~100 µs), the loop's data read into the cache
  // at the start of the spin. On the simulated clock (time scale above 1) none of that: the loop only sleeps
  // (a spin there bought no precision anyone reads and cost 30 % of a core at 10 times real time).
  prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);
  sched_param sp{};
  sp.sched_priority = 80;
  const bool real_time = c_.time_scale == 1.0;
  if (real_time && pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) != 0)
    fmt::print(stderr, "dishmotiond: the loop runs without real-time priority (SCHED_FIFO not permitted)\n");
  const double period = c_.controller.period;
  const auto kSpin = std::chrono::duration_cast<clock::duration>(
      std::chrono::duration<double>(real_time ? std::min(300e-6, period / 4) : 0.0));
  const auto real_period = std::chrono::duration<double>(period / c_.time_scale);
  auto next = clock::now();
  std::uint64_t k = 0;
  const double sim0 = sim_now_.load();
  while (running_.load(std::memory_order_relaxed)) {
    // Sleep in steps of at most 1 ms: a vCPU left idle for the whole 10 ms of a 100 Hz period is woken late
    // by this VM's hypervisor (p99 lateness 2 ms, against 34 µs at 1 kHz, whose sleeps are short).
    for (auto now = clock::now(); now < next - kSpin; now = clock::now())
      std::this_thread::sleep_until(std::min(next - kSpin, now + std::chrono::milliseconds(1)));
    // The period's data into the cache while spinning (compute is timed from `next`); on the simulated clock
    // there is no spin to hide it in, and no deadline it would help.
    if (real_time) controller_->warm();
    while (clock::now() < next) {
    }
    const auto woke = clock::now();
    const double late = std::chrono::duration<double>(woke - next).count();
    const double t = sim0 + static_cast<double>(k) * period;
    sim_now_.store(t);
    controller_->step(t);
    const double compute = std::chrono::duration<double>(clock::now() - woke).count();
    const std::uint64_t n = timing_count_.load(std::memory_order_relaxed);
    late_[n % kTimingRing] = static_cast<float>(late);
    compute_[n % kTimingRing] = static_cast<float>(compute);
    timing_count_.store(n + 1, std::memory_order_release);
    ++k;
    next += std::chrono::duration_cast<clock::duration>(real_period);
    if (clock::now() > next) {
      // Overrun: this period's work ended after the next one was due. Skip no period on the simulated clock
      // (time stays consistent); in real time the loop catches up from now.
      overruns_.fetch_add(1, std::memory_order_relaxed);
      if (real_time) {
        const auto now = clock::now();
        while (next < now) {
          next += std::chrono::duration_cast<clock::duration>(real_period);
          ++k;
        }
      }
    }
  }
}

void Service::drain() {
  Event e;
  std::vector<std::string> out;
  std::vector<Sample> batch;
  {
    // One transaction for everything of this batch, the events and the telemetry, committed under the
    // store's lock without waiting for the disk; then made durable (one fdatasync of the log) outside the
    // lock, so that a command's commit never waits for a batch's fsync, and only then published.
    // The store failing (a full disk): the events still go to the stream (without an id), what the batch
    // held is lost to the record, and the status warns (kWarnStore) until a commit succeeds again.
    std::vector<std::pair<Event, std::string>> events;
    while (controller_->next_event(e))
      events.emplace_back(e, e.axis >= 0 ? axis_names_[static_cast<std::size_t>(e.axis)] : "");
    Sample q;
    while (batch.size() < 10000 && controller_->next_sample(q)) batch.push_back(q);
    std::lock_guard<std::mutex> lock(store_mutex_);
    std::vector<std::uint64_t> ids;
    try {
      Transaction tx(*store_, false);
      for (const auto& [ev, axis] : events) {
        ids.push_back(store_->add_event(ev, axis));
        if (ev.kind == Event::Kind::kCompletion && ev.command)
          store_->complete_command(ev.command, ev.completion, ev.text);
      }
      store_->add_samples(batch, axis_names_);
      tx.commit();
      controller_->store_failing(false);
    } catch (const StoreError& ex) {
      ids.clear();
      controller_->store_failing(true);
      if (!store_failed_said_.exchange(true)) fmt::print(stderr, "dishmotiond: record: {}\n", ex.what());
    }
    for (std::size_t k = 0; k < events.size(); ++k) {
      json j = event_json(k < ids.size() ? ids[k] : 0, events[k].first, events[k].second);
      if (k >= ids.size()) j["id"] = nullptr;
      j["type"] = "event";
      out.push_back(json_text(j));
    }
  }
  try {
    store_->sync();
  } catch (const StoreError& ex) {
    controller_->store_failing(true);
    if (!store_failed_said_.exchange(true)) fmt::print(stderr, "dishmotiond: record: {}\n", ex.what());
  }
  bool listened;
  {
    std::lock_guard<std::mutex> lock(listeners_mutex_);
    listened = !listeners_.empty();
  }
  // A sample's JSON (with its pose: a forward solve) only for a stream that someone reads.
  if (listened)
    for (const Sample& s : batch) out.push_back(json_text(sample_json(s, controller_->positioner())));
  std::lock_guard<std::mutex> lock(listeners_mutex_);
  for (const std::string& m : out)
    for (auto& [id, f] : listeners_) f(m);
}

void Service::recorder() {
  double last_retention = 0.0;
  std::uint64_t batches = 0;
  while (running_.load()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));  // one telemetry transaction per 100 ms
    try {
      drain();
      // The WAL into the file every 10 s (the commits themselves never checkpoint: record.hpp).
      if (++batches % 100 == 0) store_->checkpoint();
      if (now() - last_retention > 3600) {
        last_retention = now();
        std::lock_guard<std::mutex> lock(store_mutex_);
        store_->retain(now() - c_.retention);
      }
    } catch (const Error& ex) {
      fmt::print(stderr, "dishmotiond: record: {}\n", ex.what());
    }
  }
}

bool Service::stop() {
  if (!running_.load() || stopping_.exchange(true)) return false;
  // Every axis to rest: a stop command, then wait (on the service's clock) until nothing moves.
  (void)submit(cmd::Stop{}, "service", "shutdown");
  // Until the demands are at rest and the axes have followed them, for 0.2 s of the service's clock (one
  // reading is not enough: a drive settling onto its set point passes through zero speed, where friction
  // holds it for a period), 10 s of real time at most.
  constexpr double kRestSpeed = 1e-7;  // [m/s]: 0.1 µm/s, below any encoder's resolution per period
  constexpr double kRestFor = 0.2;     // [s] of the service's clock
  double rest_since = -1.0;
  auto at_rest = [&] {
    const Status s = controller_->status();
    bool still = !s.moving;
    for (int i = 0; i < s.axes && still; ++i)
      still = std::abs(s.axis[static_cast<std::size_t>(i)].speed) <= kRestSpeed;
    if (!still) {
      rest_since = -1.0;
      return false;
    }
    if (rest_since < 0) rest_since = s.time;
    return s.time - rest_since >= kRestFor;
  };
  bool rest = at_rest();
  for (int i = 0; i < 2000 && !rest; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    rest = at_rest();
  }
  running_ = false;
  if (loop_thread_.joinable()) loop_thread_.join();
  if (recorder_thread_.joinable()) recorder_thread_.join();
  // One last period from this thread (the loop's is gone), with its sample: the record ends at rest.
  controller_->sample_next();
  controller_->step(now() + c_.controller.period);
  drain();
  return rest;
}

json Service::submit(const json& request, const std::string& front, const std::string& who,
                     int& http_status) {
  std::optional<Command> cmd;
  try {
    cmd = parse_command(request, controller_->positioner());
  } catch (const Error& e) {
    http_status = 400;
    return {{"answer", "rejected"}, {"code", to_string(Refusal::kArgument)}, {"reason", e.what()}};
  }
  http_status = 200;
  const Submitted s =
      record_and_submit(*cmd, request.contains("args") ? json_text(request["args"]) : "{}", front, who);
  json out = {{"id", s.id}, {"answer", s.answer.accepted ? "accepted" : "rejected"}};
  // Not carried out because the record cannot be written: the service is unavailable, not the request bad.
  if (!s.answer.accepted && s.answer.code == Refusal::kStore) http_status = 503;
  if (!s.answer.accepted) {
    out["code"] = to_string(s.answer.code);
    out["reason"] = s.answer.reason;
    out["refused_by"] = s.answer.by_state() ? "state" : "values";
  }
  return out;
}

Submitted Service::submit(const Command& cmd, const std::string& front, const std::string& who) {
  return record_and_submit(cmd, json_text(args_json(cmd, controller_->positioner())), front, who);
}

Submitted Service::record_and_submit(const Command& cmd, const std::string& args, const std::string& front,
                                     const std::string& who) {
  const auto t0 = std::chrono::steady_clock::now();
  std::lock_guard<std::mutex> command_lock(command_mutex_);
  // The time from the call to the durable answer (the lock wait included), for loop_stats().
  struct Timed {
    Service& s;
    std::chrono::steady_clock::time_point t0;
    ~Timed() {
      s.command_time_[s.commands_timed_++ % kCommandRing] =
          std::chrono::duration<float>(std::chrono::steady_clock::now() - t0).count();
    }
  } timed{*this, t0};
  // The state the previous accepted command leaves, before this one is checked: the loop takes a command at
  // its next period; one that comes sooner (enable then move, rotctld's "S K") waits for it, a few periods of
  // real time at most (the loop may be late, or stopping). A command alone does not wait.
  if (running_.load() && controller_->status().applied < last_queued_) {
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::duration<double>(4 * c_.controller.period / c_.time_scale + 5e-3);
    while (controller_->status().applied < last_queued_ && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
  const double t = now();
  const std::string name(to_string(cmd.kind()));
  // The command and its answer in one transaction, committed (synchronous=FULL) before anything of the
  // command takes effect (Controller::Record), and before the answer goes out. If the process dies between
  // the commit and the queueing, the command is recorded as accepted and was not carried out: the record
  // shows it without a completion.
  // The store failing (a full or read-only disk): the command is refused with code store and never carried
  // out, the status warns (kWarnStore) until a commit succeeds again. The one exception is the service's own
  // stop (SIGTERM and the like): it goes to the loop whatever the disk does, said on stderr.
  const bool own_stop = front == "service";
  std::string rejection;  // the event of a rejected command, published once committed
  Submitted out;
  {
    std::lock_guard<std::mutex> lock(store_mutex_);
    std::optional<Transaction> tx;
    std::string failure;
    auto failed = [&](const StoreError& e) {
      tx.reset();  // rolled back
      rejection.clear();
      failure = e.what();
      controller_->store_failing(true);
      if (own_stop)
        fmt::print(stderr, "dishmotiond: {} from the service carried out unrecorded: {}\n", name, failure);
    };
    try {
      tx.emplace(*store_);
      out.id = store_->add_command(t, name, args, front, who);
    } catch (const StoreError& e) {
      failed(e);
      out.id = ++unrecorded_id_;
    }
    auto refusal = [&]() -> std::string {
      return own_stop ? "" : "not carried out: the record cannot be written: " + failure;
    };
    auto record = [&](const Answer& a) -> std::string {
      if (!failure.empty()) return refusal();
      try {
        store_->answer_command(out.id, a.accepted, a.reason, a.code);
        // Done at once: set_elevation, and points appended to a running program track.
        if (a.accepted && a.complete) store_->complete_command(out.id, Completion::kDone, "");
        if (!a.accepted) {
          // An event as well, so that the operator sees what a client (a protocol front above all) was refused.
          Event e;
          e.kind = Event::Kind::kRejection;
          e.refusal = a.code;
          e.time = t;
          e.command = out.id;
          fmt::format_to_n(e.text, sizeof e.text - 1, "{} from {} ({}) rejected: {}", name, front, who, a.reason);
          json j = event_json(store_->add_event(e, ""), e, "");
          j["type"] = "event";
          rejection = json_text(j);
        }
        tx->commit();
        controller_->store_failing(false);
        return "";
      } catch (const StoreError& e) {
        failed(e);
        return refusal();
      }
    };
    // Once stopping (SIGTERM), only the service's own stop is taken: the loop will not carry out another.
    if (stopping_.load() && !own_stop) {
      const Answer refused =
          Answer::refuse(Refusal::kState, "the service is stopping: every axis to rest, then exit");
      const std::string why = record(refused);
      out.answer = why.empty() ? refused : Answer::refuse(Refusal::kStore, why);
    } else {
      out.answer = controller_->submit(cmd, out.id, t, record);
      if (out.answer.accepted && !out.answer.complete) last_queued_ = out.id;  // queued for the loop
    }
  }
  if (!rejection.empty()) {
    std::lock_guard<std::mutex> lock(listeners_mutex_);
    for (auto& [lid, f] : listeners_) f(rejection);
  }
  return out;
}

Status Service::snapshot() const { return controller_->status(); }

json Service::status() { return status_json(controller_->status(), controller_->positioner()); }

json Service::axes() {
  std::lock_guard<std::mutex> lock(command_mutex_);  // the limits are the command side's
  json out = json::array();
  const auto& lim = controller_->limits();
  for (std::size_t i = 0; i < controller_->positioner().axes().size(); ++i) {
    const operations::Axis& a = controller_->positioner().axes()[i];
    const SwitchPositions sw = controller_->switches(static_cast<int>(i));
    out.push_back({{"name", a.name},
                   {"unit", "mm"},
                   {"drive", a.drive},
                   {"stroke_mm", {units::m_to_mm(a.stroke.lower), units::m_to_mm(a.stroke.upper)}},
                   {"prelimit_mm", {units::m_to_mm(sw.prelimit_lower), units::m_to_mm(sw.prelimit_upper)}},
                   {"final_limit_mm", {units::m_to_mm(sw.final_lower), units::m_to_mm(sw.final_upper)}},
                   {"speed_mm_s", units::m_to_mm(lim[i].velocity)},
                   {"acceleration_mm_s2", units::m_to_mm(lim[i].acceleration)},
                   {"jerk_mm_s3", units::m_to_mm(lim[i].jerk)}});
  }
  return out;
}

json Service::config() {
  const operations::PositionerDescription& d = controller_->positioner().description();
  json receivers = json::array();
  for (const auto& r : controller_->positioner().receivers()) {
    json j = {{"code", r.code}, {"focus", r.focus}, {"description", r.description}, {"axes", r.actuators}};
    // Positions that do not depend on the elevation (the primary-focus receivers'): given as such.
    json fixed = json::object();
    for (std::size_t k = 0; k < r.polynomials.size() && k < r.actuators.size(); ++k) {
      const auto& c = r.polynomials[k].c;
      if (c[1] != 0 || c[2] != 0 || c[3] != 0 || c[4] != 0) {
        fixed = nullptr;
        break;
      }
      fixed[r.actuators[k]] = units::m_to_mm(c[0]);
    }
    if (fixed.is_object() && !fixed.empty()) j["positions_mm"] = fixed;
    receivers.push_back(j);
  }
  json mount = nullptr;
  if (const xy::XyMount* m = controller_->positioner().xy_mount())
    mount = {{"kind", "xy"},
             {"name", m->description().name},
             {"orientation", m->description().orientation == xy::Orientation::kEastWest ? "XYEW" : "XYNS"},
             {"elevation_limit_deg", units::rad_to_deg(m->description().elevation_limit)},
             {"keyhole_warning_deg", units::rad_to_deg(m->description().keyhole_warning)},
             {"site", c_.controller.site.name},
             {"latitude_deg", units::rad_to_deg(c_.controller.site.latitude)},
             {"longitude_deg", units::rad_to_deg(c_.controller.site.longitude)}};
  json focus_change = nullptr;
  if (d.has_focus_change) {
    focus_change = {{"subreflector_park_mm", json::object()}, {"receiver_park_mm", json::object()}};
    for (const auto& [n, v] : d.focus_change.subreflector_park)
      focus_change["subreflector_park_mm"][n] = units::m_to_mm(v);
    for (const auto& [n, v] : d.focus_change.receiver_park)
      focus_change["receiver_park_mm"][n] = units::m_to_mm(v);
  }
  return {{"positioner", d.name},
          {"version", kVersion},
          {"kind", mount.is_null() ? "subreflector" : "xy"},
          {"focus_change", focus_change},
          {"xy_mount", mount},
          {"source", d.source},
          {"simulated", c_.controller.simulated},
          {"loop_rate_hz", 1.0 / c_.controller.period},
          {"telemetry_rate_hz", 1.0 / c_.controller.telemetry_interval},
          {"time_scale", c_.time_scale},
          {"elevation_stale_s", c_.controller.elevation_stale},
          {"following_error_limit_mm", units::m_to_mm(c_.controller.following_error)},
          {"position_tolerance_mm", units::m_to_mm(d.position_tolerance)},
          {"settle_s", d.settle_time},
          {"retention_s", c_.retention},
          {"state_dir", c_.state_dir},
          {"receivers", receivers},
          {"axes", axes()}};
}

json Service::sky() const {
  const xy::XyMount* m = controller_->positioner().xy_mount();
  if (!m) return nullptr;
  xy::SkyGrid g;
  g.az_step = g.el_step = units::deg_to_rad(2.0);
  const xy::ReachableSky r = xy::reachable_sky(*m, g);
  json reachable = json::array();
  for (float v : r.reachable) reachable.push_back(v > 0.5f ? 1 : 0);
  json keyholes = json::array();
  for (const xy::XyMount::Sky& k : m->keyholes())
    keyholes.push_back(
        {{"azimuth_deg", units::rad_to_deg(k.azimuth)}, {"elevation_deg", units::rad_to_deg(k.elevation)}});
  return {{"az_step_deg", 2.0},
          {"el_step_deg", 2.0},
          {"az_count", g.az_count()},
          {"el_count", g.el_count()},
          {"el_min_deg", 0.0},
          {"reachable", reachable},
          {"order", "elevation outer, azimuth inner"},
          {"reachable_fraction", r.fraction},
          {"full_coverage_elevation_deg", units::rad_to_deg(r.full_coverage_elevation)},
          {"elevation_limit_deg", units::rad_to_deg(m->description().elevation_limit)},
          {"keyhole_warning_deg", units::rad_to_deg(m->description().keyhole_warning)},
          {"keyholes", keyholes}};
}

json Service::command(std::uint64_t id) { return store_->command(id); }

json Service::events(std::uint64_t since, int limit) {
  if (limit < 1 || limit > 10000) throw InputError(fmt::format("limit = {} is outside [1, 10000]", limit));
  return store_->events_since(since, limit);
}

json Service::last_events(int n) {
  if (n < 1 || n > 10000) throw InputError(fmt::format("last = {} is outside [1, 10000]", n));
  const std::uint64_t last = store_->last_event_id();
  return store_->events_since(last > static_cast<std::uint64_t>(n) ? last - static_cast<std::uint64_t>(n) : 0,
                              n);
}

TelemetryPage Service::telemetry(const TelemetryQuery& query) {
  if (!(query.interval >= 0 && query.interval <= 86400))
    throw InputError(fmt::format("interval_s = {} is outside [0, 86400] s", query.interval));
  return store_->telemetry(query);
}

json Service::position_at(double time) { return store_->position_at(time); }

void Service::in_background(const std::function<void()>& work) {
  // Two: a core's worth of reads on this 2-core target, and fewer than the record's read connections (the
  // other reads, a command by id, a position, never wait for one).
  std::call_once(background_started_, [this] { background_ = std::make_unique<Background>(2); });
  background_->run(work);
}

LoopStats Service::loop_stats() const {
  LoopStats s;
  const std::uint64_t n = timing_count_.load(std::memory_order_acquire);
  s.periods = n;
  s.overruns = overruns_.load();
  const std::size_t m = static_cast<std::size_t>(std::min<std::uint64_t>(n, kTimingRing));
  if (m == 0) return s;
  std::vector<float> l(late_.get(), late_.get() + m), c(compute_.get(), compute_.get() + m);
  std::sort(l.begin(), l.end());
  std::sort(c.begin(), c.end());
  auto at = [&](const std::vector<float>& v, double q) {
    return static_cast<double>(v[static_cast<std::size_t>(q * static_cast<double>(m - 1))]);
  };
  s.late_p50 = at(l, 0.5);
  s.late_p99 = at(l, 0.99);
  s.late_max = static_cast<double>(l.back());
  s.compute_p50 = at(c, 0.5);
  s.compute_p99 = at(c, 0.99);
  s.compute_max = static_cast<double>(c.back());
  std::lock_guard<std::mutex> lock(command_mutex_);
  const std::size_t k = std::min<std::size_t>(commands_timed_, kCommandRing);
  if (k > 0) {
    std::vector<float> a(command_time_.begin(), command_time_.begin() + static_cast<std::ptrdiff_t>(k));
    std::sort(a.begin(), a.end());
    s.commands = commands_timed_;
    s.command_p50 = static_cast<double>(a[(k - 1) / 2]);
    s.command_p99 = static_cast<double>(a[static_cast<std::size_t>(0.99 * static_cast<double>(k - 1))]);
    s.command_max = static_cast<double>(a.back());
  }
  return s;
}

int Service::subscribe(std::function<void(const std::string&)> f) {
  std::lock_guard<std::mutex> lock(listeners_mutex_);
  const int id = next_listener_++;
  listeners_[id] = std::move(f);
  return id;
}

void Service::unsubscribe(int id) {
  std::lock_guard<std::mutex> lock(listeners_mutex_);
  listeners_.erase(id);
}

}  // namespace dishmotion::service
