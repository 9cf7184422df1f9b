// DishmotionPositioner (devices.hpp, docs/tango.md): one antenna's dishmotiond as a Tango device.
//
// Threads: Tango's (reads and commands, under the device's monitor) and the stream's (api::Stream). The
// stream's thread writes the view under mutex_, then takes the device's monitor to copy it into what the
// attributes show and push their events; reads copy under the monitor too. Commands go straight to the
// service over HTTP (the service records and answers each before it returns) and never wait on the stream.

#include <cctype>
#include <fmt/format.h>

#include <sys/time.h>
#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "devices.hpp"

namespace dishmotion::tango {

using nlohmann::json;

namespace {

// A command's whole round trip to the service; below Tango's default client timeout (3 s) so that a client
// gets the service's silence as DISHMOTION_NO_SERVICE rather than its own timeout.
constexpr std::chrono::milliseconds kRequestTimeout{2500};

// The order a pose's coordinates are shown in: the subreflector's, then the XY mount's; others after them.
const std::vector<std::string> kPoseOrder = {"x_mm",
                                             "y_mm",
                                             "z_mm",
                                             "theta_x_deg",
                                             "theta_y_deg",
                                             "azimuth_deg",
                                             "elevation_deg",
                                             "demand_azimuth_deg",
                                             "demand_elevation_deg"};

// Motion states in which the axes are being moved to somewhere (the Tango MOVING state).
bool transient(const std::string& motion) {
  static const std::vector<std::string> moving = {
      "STARTING", "SCANNING", "BEAM_SWITCHING", "TRANSFER_TO_PRIMARY", "TRANSFER_TO_SECONDARY",
      "PARKING",  "STOPPING"};
  return std::find(moving.begin(), moving.end(), motion) != moving.end();
}

// j[key], or null when j is not an object or has no such key (operator[] on a const json must not miss).
const json& field(const json& j, const char* key) {
  static const json none;
  if (!j.is_object()) return none;
  const auto it = j.find(key);
  return it == j.end() ? none : *it;
}

std::string text_of(const json& j, const char* key) {
  return j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : std::string();
}

void parse_pose(const json& pose, View& v) {
  v.pose_names.clear();
  v.pose.clear();
  if (!pose.is_object()) return;  // null: the lengths are outside the mechanism's geometry
  std::vector<std::string> keys;
  for (const auto& name : kPoseOrder)
    if (pose.contains(name) && pose[name].is_number()) keys.push_back(name);
  for (const auto& [k, value] : pose.items())
    if (value.is_number() && std::find(keys.begin(), keys.end(), k) == keys.end()) keys.push_back(k);
  for (const auto& k : keys) {
    v.pose_names.push_back(k);
    v.pose.push_back(pose[k].get<double>());
  }
}

// The positions of a status's or a sample's axes (in the service's order).
void parse_axes(const json& axes, View& v) {
  if (!axes.is_array()) return;
  const std::size_t n = axes.size();
  v.axes.resize(n);
  v.demand_mm.resize(n);
  v.actual_mm.resize(n);
  v.error_mm.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const json& a = axes[i];
    v.axes[i] = text_of(a, "name");
    v.demand_mm[i] = a.value("demand_mm", 0.0);
    v.actual_mm[i] = a.value("actual_mm", 0.0);
    v.error_mm[i] = a.value("error_mm", 0.0);
  }
}

void parse_status(const json& s, View& v) {
  v.summary = text_of(s, "summary_state");
  v.motion = text_of(s, "motion_state");
  v.receiver = text_of(s, "receiver");
  v.elevation_deg.reset();
  if (field(s, "elevation_deg").is_number()) v.elevation_deg = field(s, "elevation_deg").get<double>();
  v.elevation_tracking = s.value("elevation_tracking", false);
  v.time = s.value("time", 0.0);
  parse_axes(field(s, "axes"), v);
  const json& off = field(s, "offsets");
  v.offset_mm.assign(v.axes.size(), 0.0);
  for (std::size_t i = 0; i < v.axes.size(); ++i)
    if (const json& o = field(off, v.axes[i].c_str()); o.is_object())
      v.offset_mm[i] = o.value("user_mm", 0.0) + o.value("system_mm", 0.0);
  parse_pose(field(s, "pose"), v);
  auto notes = [](const json& details, std::vector<std::string>& names) {
    std::vector<std::string> out;
    names.clear();
    if (!details.is_array()) return out;
    for (const auto& d : details) {
      out.push_back(fmt::format("{}: {}", text_of(d, "name"), text_of(d, "text")));
      names.push_back(text_of(d, "name"));
    }
    return out;
  };
  v.faults = notes(field(s, "fault_details"), v.fault_names);
  v.warnings = notes(field(s, "warning_details"), v.warning_names);
}

std::vector<std::string> names_of(const json& list) {
  std::vector<std::string> out;
  if (list.is_array())
    for (const auto& n : list)
      if (n.is_string()) out.push_back(n.get<std::string>());
  return out;
}

timeval timeval_of(double t) {
  timeval tv{};
  const double whole = std::floor(t);
  tv.tv_sec = static_cast<time_t>(whole);
  tv.tv_usec = static_cast<suseconds_t>(std::lround((t - whole) * 1e6));
  if (tv.tv_usec >= 1000000) {
    tv.tv_sec += 1;
    tv.tv_usec -= 1000000;
  }
  return tv;
}

// Tango keeps the pointers a string spectrum is given; they point into `names`, which outlives the send.
void point_into(const std::vector<std::string>& names, std::vector<Tango::DevString>& out) {
  out.resize(names.size());
  for (std::size_t i = 0; i < names.size(); ++i) out[i] = const_cast<char*>(names[i].c_str());
}

[[noreturn]] void fail(const std::string& reason, const std::string& desc, const std::string& origin) {
  Tango::Except::throw_exception(reason, latin1(desc), latin1(origin));
}

long length(const std::vector<double>& v) { return static_cast<long>(v.size()); }
long length(const std::vector<Tango::DevString>& v) { return static_cast<long>(v.size()); }

}  // namespace

Tango::DevState state_of(const View& v) {
  if (!v.link) return Tango::UNKNOWN;
  if (v.summary == "FAULT") return Tango::FAULT;
  if (v.summary == "DISABLED" || v.summary == "OFFLINE") return Tango::DISABLE;
  if (v.summary == "STANDBY") return Tango::STANDBY;
  if (v.summary != "ENABLED") return Tango::UNKNOWN;
  if (!v.warnings.empty()) return Tango::ALARM;
  if (transient(v.motion)) return Tango::MOVING;
  return Tango::ON;
}

std::string status_of(const View& v, const std::string& url) {
  if (!v.link)
    return fmt::format("No link to dishmotiond at {}: {}", url,
                       v.link_error.empty() ? "connecting" : v.link_error);
  std::string s = fmt::format("dishmotiond at {}: {}, motion {}", url, v.summary, v.motion);
  s += v.receiver.empty() ? ", no receiver" : ", receiver " + v.receiver;
  s += v.elevation_deg ? fmt::format(", elevation {:.3f} deg", *v.elevation_deg)
                       : std::string(", elevation unknown");
  if (v.elevation_tracking) s += ", tracking the elevation";
  for (const auto& f : v.faults) s += "\nFAULT " + f;
  for (const auto& w : v.warnings) s += "\nWARNING " + w;
  return s;
}

// ---- the device ------------------------------------------------------------------------------------------

Positioner::Positioner(Tango::DeviceClass* cls, const std::string& name)
    : TANGO_BASE_CLASS(cls, name.c_str()) {
  init_device();
}

Positioner::~Positioner() { delete_device(); }

void Positioner::init_device() {
  // The properties; without them (or with -nodb, which has none) DISHMOTION_URL and DISHMOTION_TOKEN_FILE, as
  // for indi_dishmotion, then dishmotiond's own defaults.
  const char* env_url = std::getenv("DISHMOTION_URL");
  const char* env_token = std::getenv("DISHMOTION_TOKEN_FILE");
  url_ = env_url ? env_url : "http://127.0.0.1:8470";
  token_file_ = env_token ? env_token : "dishmotion-state/token";
  if (Tango::Util::_UseDb) {
    Tango::DbData data;
    data.push_back(Tango::DbDatum("ServiceURL"));
    data.push_back(Tango::DbDatum("TokenFile"));
    get_db_device()->get_property(data);
    if (!data[0].is_empty()) data[0] >> url_;
    if (!data[1].is_empty()) data[1] >> token_file_;
  }

  // Numbers: Tango decides from the attribute's abs_change (change) and archive_abs_change/archive_period
  // (archive), pushed at every sample. The rest are pushed by this device when they differ.
  for (const char* a :
       {"Elevation", "DemandPositions", "ActualPositions", "FollowingErrors", "Offsets", "Pose"}) {
    set_change_event(a, true, true);
    set_archive_event(a, true, true);
  }
  for (const char* a : {"State", "Status", "MotionState", "Receiver", "Tracking", "ElevationTracking",
                        "AxisNames", "PoseNames", "Faults", "Warnings"}) {
    set_change_event(a, true, false);
    set_archive_event(a, true, false);
  }

  std::string token;
  token_error_.clear();
  if (!token_file_.empty()) {
    try {
      token = api::read_token(token_file_);
    } catch (const std::exception& e) {
      token_error_ = fmt::format("{} (the TokenFile property)", e.what());
    }
  }
  try {
    client_ = std::make_unique<api::Client>(url_, token, kRequestTimeout);
  } catch (const std::exception& e) {
    {
      std::lock_guard lock(mutex_);
      view_ = View{};
      view_.link_error = fmt::format("{} (the ServiceURL property)", e.what());
    }
    copy_shown();
    return;
  }
  stopping_ = false;
  stream_ = std::make_unique<api::Stream>(
      url_, token, [this](const json& m) { on_message(m); },
      [this](bool up, const std::string& why) { on_link(up, why); });
}

void Positioner::delete_device() {
  stopping_ = true;
  stream_.reset();  // joins the stream's thread
  client_.reset();
}

void Positioner::on_link(bool up, const std::string& why) {
  bool lost;
  {
    std::lock_guard lock(mutex_);
    lost = view_.link && !up;
    view_.link = up;
    if (!up) view_.link_error = why;  // the latest reason (each retry's)
  }
  // Up: the status message that follows publishes. Lost: State UNKNOWN and an error event on each attribute.
  if (lost) publish();
}

void Positioner::on_message(const json& m) {
  const std::string type = text_of(m, "type");
  if (type == "status" && field(m, "status").is_object()) {
    std::lock_guard lock(mutex_);
    parse_status(field(m, "status"), view_);
  } else if (type == "sample") {
    bool states_changed = false;
    {
      std::lock_guard lock(mutex_);
      const double t = m.value("time", 0.0);
      if (t < view_.time) return;  // older than a status fetched after an event
      // A fault or warning that comes or goes need not be an event (a warning that clears is none).
      states_changed = text_of(m, "summary_state") != view_.summary ||
                       text_of(m, "motion_state") != view_.motion ||
                       names_of(field(m, "faults")) != view_.fault_names ||
                       names_of(field(m, "warnings")) != view_.warning_names;
      view_.time = t;
      view_.summary = text_of(m, "summary_state");
      view_.motion = text_of(m, "motion_state");
      view_.elevation_deg.reset();
      if (field(m, "elevation_deg").is_number())
        view_.elevation_deg = field(m, "elevation_deg").get<double>();
      parse_axes(field(m, "axes"), view_);
      if (view_.offset_mm.size() != view_.axes.size()) view_.offset_mm.assign(view_.axes.size(), 0.0);
      parse_pose(field(m, "pose"), view_);
    }
    // A sample has the states, positions and the faults' and warnings' names; the receiver, offsets and the
    // faults' and warnings' texts come with the status.
    if (states_changed) refresh();
  } else if (type == "event") {
    refresh();  // every event may change what a sample does not carry
  } else {
    return;
  }
  publish();
}

void Positioner::refresh() {
  try {
    const json s = client_->get("/api/v1/status");
    std::lock_guard lock(mutex_);
    parse_status(s, view_);
  } catch (const std::exception&) {
    // The stream says whether the service is there; a failed GET leaves the last status shown.
  }
}

void Positioner::copy_shown() {
  std::lock_guard lock(mutex_);
  shown_ = view_;
  tv_ = timeval_of(shown_.time);
}

void Positioner::publish() {
  if (stopping_) return;
  try {
    Tango::AutoTangoMonitor monitor(this);
    const View before = shown_;
    copy_shown();
    const View& v = shown_;
    const Tango::DevState state = state_of(v);
    const std::string status = status_of(v, url_);
    if (state != pushed_state_ || latin1(status) != pushed_status_) {
      pushed_state_ = state;
      pushed_status_ = latin1(status);
      // Tango sends the State and Status it holds (set_state, set_status), whatever the pointer given.
      set_state(state);
      set_status(pushed_status_);
      Tango::DevState st = state;
      push_change_event("State", &st);
      push_archive_event("State", &st);
      Tango::DevString p = const_cast<char*>(pushed_status_.c_str());
      push_change_event("Status", &p);
      push_archive_event("Status", &p);
    }
    if (!v.link) {
      if (before.link) {
        Tango::DevFailed e;
        e.errors.length(1);
        e.errors[0].reason = Tango::string_dup("DISHMOTION_NO_SERVICE");
        e.errors[0].desc = Tango::string_dup(pushed_status_.c_str());
        e.errors[0].origin = Tango::string_dup("DishmotionPositioner stream");
        e.errors[0].severity = Tango::ERR;
        for (const char* a : {"Elevation", "DemandPositions", "ActualPositions", "FollowingErrors", "Offsets",
                              "Pose", "MotionState", "Receiver", "Faults", "Warnings"}) {
          push_change_event(a, &e);
          push_archive_event(a, &e);
        }
      }
      return;
    }
    timeval tv = timeval_of(v.time);
    auto numbers = [&](const char* name, std::vector<double>& values,
                       Tango::AttrQuality q = Tango::ATTR_VALID) {
      push_change_event(name, values.data(), tv, q, length(values));
      push_archive_event(name, values.data(), tv, q, length(values));
    };
    numbers("DemandPositions", shown_.demand_mm);
    numbers("ActualPositions", shown_.actual_mm);
    numbers("FollowingErrors", shown_.error_mm);
    numbers("Offsets", shown_.offset_mm);
    numbers("Pose", shown_.pose);
    d_elevation_ = v.elevation_deg.value_or(0.0);
    push_change_event("Elevation", &d_elevation_, tv,
                      v.elevation_deg ? Tango::ATTR_VALID : Tango::ATTR_INVALID);
    push_archive_event("Elevation", &d_elevation_, tv,
                       v.elevation_deg ? Tango::ATTR_VALID : Tango::ATTR_INVALID);
    auto text = [&](const char* name, const std::string& now, const std::string& was, std::string& keep,
                    Tango::DevString& ptr) {
      if (now == was && before.link) return;
      keep = now;
      ptr = const_cast<char*>(keep.c_str());
      push_change_event(name, &ptr, tv, Tango::ATTR_VALID);
      push_archive_event(name, &ptr, tv, Tango::ATTR_VALID);
    };
    text("MotionState", v.motion, before.motion, s_motion_, p_motion_);
    text("Receiver", v.receiver, before.receiver, s_receiver_, p_receiver_);
    auto flag = [&](const char* name, bool now, bool was, Tango::DevBoolean& keep) {
      if (now == was && before.link) return;
      keep = now;
      push_change_event(name, &keep, tv, Tango::ATTR_VALID);
      push_archive_event(name, &keep, tv, Tango::ATTR_VALID);
    };
    flag("Tracking", v.motion == "TRACKING", before.motion == "TRACKING", b_tracking_);
    flag("ElevationTracking", v.elevation_tracking, before.elevation_tracking, b_elevation_tracking_);
    auto list = [&](const char* name, const std::vector<std::string>& now,
                    const std::vector<std::string>& was, std::vector<Tango::DevString>& ptrs) {
      if (now == was && before.link) return;
      point_into(now, ptrs);
      push_change_event(name, ptrs.data(), tv, Tango::ATTR_VALID, length(ptrs));
      push_archive_event(name, ptrs.data(), tv, Tango::ATTR_VALID, length(ptrs));
    };
    list("AxisNames", v.axes, before.axes, p_axes_);
    list("PoseNames", v.pose_names, before.pose_names, p_pose_names_);
    list("Faults", v.faults, before.faults, p_faults_);
    list("Warnings", v.warnings, before.warnings, p_warnings_);
  } catch (const Tango::DevFailed& e) {
    if (!stopping_) Tango::Except::print_exception(e);
    // The monitor was not free within its timeout (a long command or the device being deleted): this
    // sample's events are skipped; the next sample pushes again.
  }
}

Tango::DevState Positioner::dev_state() {
  copy_shown();
  const Tango::DevState s = state_of(shown_);
  set_state(s);
  return s;
}

Tango::ConstDevString Positioner::dev_status() {
  copy_shown();
  std::string s = status_of(shown_, url_);
  if (!token_error_.empty()) s += "\nCommands need the token: " + token_error_;
  status_ = latin1(s);
  set_status(status_);
  return status_.c_str();
}

void Positioner::read_attr_hardware(std::vector<long>&) { copy_shown(); }

void Positioner::require_link() {
  if (!shown_.link)
    fail("DISHMOTION_NO_SERVICE", status_of(shown_, url_), fmt::format("{} read", get_name()));
}

void Positioner::read_MotionState(Tango::Attribute& a) {
  require_link();
  s_motion_ = shown_.motion;
  p_motion_ = const_cast<char*>(s_motion_.c_str());
  a.set_value_date_quality(&p_motion_, tv_, Tango::ATTR_VALID);
}

void Positioner::read_Receiver(Tango::Attribute& a) {
  require_link();
  s_receiver_ = shown_.receiver;
  p_receiver_ = const_cast<char*>(s_receiver_.c_str());
  a.set_value_date_quality(&p_receiver_, tv_, Tango::ATTR_VALID);
}

void Positioner::read_Elevation(Tango::Attribute& a) {
  require_link();
  d_elevation_ = shown_.elevation_deg.value_or(0.0);
  // Unknown (never set, or the service has none): INVALID, as Tango says "no value".
  a.set_value_date_quality(&d_elevation_, tv_,
                           shown_.elevation_deg ? Tango::ATTR_VALID : Tango::ATTR_INVALID);
}

void Positioner::read_ElevationTracking(Tango::Attribute& a) {
  require_link();
  b_elevation_tracking_ = shown_.elevation_tracking;
  a.set_value_date_quality(&b_elevation_tracking_, tv_, Tango::ATTR_VALID);
}

void Positioner::read_Tracking(Tango::Attribute& a) {
  require_link();
  b_tracking_ = shown_.motion == "TRACKING";
  a.set_value_date_quality(&b_tracking_, tv_, Tango::ATTR_VALID);
}

void Positioner::read_ServiceTime(Tango::Attribute& a) {
  require_link();
  d_time_ = shown_.time;
  a.set_value_date_quality(&d_time_, tv_, Tango::ATTR_VALID);
}

// A spectrum of the shown view, dated with its sample (under the monitor, as every read).
void Positioner::show(Tango::Attribute& a, std::vector<double>& values) {
  require_link();
  a.set_value_date_quality(values.data(), tv_, Tango::ATTR_VALID, length(values));
}

void Positioner::show(Tango::Attribute& a, const std::vector<std::string>& names,
                      std::vector<Tango::DevString>& ptrs) {
  require_link();
  point_into(names, ptrs);
  a.set_value_date_quality(ptrs.data(), tv_, Tango::ATTR_VALID, length(ptrs));
}

void Positioner::read_AxisNames(Tango::Attribute& a) { show(a, shown_.axes, p_axes_); }
void Positioner::read_PoseNames(Tango::Attribute& a) { show(a, shown_.pose_names, p_pose_names_); }
void Positioner::read_Faults(Tango::Attribute& a) { show(a, shown_.faults, p_faults_); }
void Positioner::read_Warnings(Tango::Attribute& a) { show(a, shown_.warnings, p_warnings_); }
void Positioner::read_DemandPositions(Tango::Attribute& a) { show(a, shown_.demand_mm); }
void Positioner::read_ActualPositions(Tango::Attribute& a) { show(a, shown_.actual_mm); }
void Positioner::read_FollowingErrors(Tango::Attribute& a) { show(a, shown_.error_mm); }
void Positioner::read_Offsets(Tango::Attribute& a) { show(a, shown_.offset_mm); }
void Positioner::read_Pose(Tango::Attribute& a) { show(a, shown_.pose); }

std::string Positioner::submit(const std::string& origin, const std::string& command, const json& args) {
  if (!client_) fail("DISHMOTION_NO_SERVICE", status_of(shown_, url_), origin);
  api::Answer a;
  try {
    a = client_->command(command, args);
  } catch (const std::exception& e) {
    fail("DISHMOTION_NO_SERVICE", e.what(), origin);
  }
  if (a.accepted) return a.body.dump();
  if (a.http_status == 401 || a.http_status == 403)
    fail("DISHMOTION_TOKEN",
         fmt::format("dishmotiond at {} refused the token{}: {}", url_,
                     token_file_.empty() ? " (no TokenFile property)" : " of " + token_file_,
                     token_error_.empty() ? a.reason : token_error_),
         origin);
  // The service's refusal code as the error's reason (DISHMOTION_STROKE, DISHMOTION_STATE, …): what a
  // client matches (docs/tango.md).
  if (!a.code.empty()) {
    std::string code = "DISHMOTION_";
    for (char c : a.code) code += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    fail(code, a.reason,
         fmt::format("{} ({}: refused by its {})", origin, url_, a.refused_by.empty() ? "values" : a.refused_by));
  }
  fail("DISHMOTION_BAD_REQUEST", a.reason, fmt::format("{} ({}: HTTP {})", origin, url_, a.http_status));
}

}  // namespace dishmotion::tango
