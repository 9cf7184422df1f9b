#include "dishmotion/service/rotctld.hpp"

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <vector>

#include <fmt/format.h>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/service/service.hpp"
#include "dishmotion/version.hpp"
#include "dishmotion/xy/xy_mount.hpp"

namespace dishmotion::service {

using nlohmann::json;

namespace {

// Hamlib's command table (tests/rotctl_parse.c, test_list): the letter, the long name and the number of
// arguments read. Those this front does not provide are answered RIG_ENAVAIL, their arguments consumed so
// that the rest of the line is read as rotctld would.
struct Entry {
  unsigned char letter;
  const char* name;
  int args;
  bool provided;
};
constexpr unsigned char kDumpState = 0x8f;  // Hamlib's code for \dump_state (no letter)
constexpr Entry kTable[] = {
    {'P', "set_pos", 2, true},     {'p', "get_pos", 0, true},
    {'K', "park", 0, true},        {'S', "stop", 0, true},
    {'M', "move", 2, true},        {'_', "get_info", 0, true},
    {'s', "get_status", 0, true},  {kDumpState, "dump_state", 0, true},
    {'R', "reset", 1, false},      {'V', "set_level", 2, false},
    {'v', "get_level", 1, false},  {'U', "set_func", 2, false},
    {'u', "get_func", 1, false},   {'X', "set_parm", 2, false},
    {'x', "get_parm", 1, false},   {'C', "set_conf", 2, false},
    {'1', "dump_caps", 0, false},  {'3', "dump_conf", 0, false},
    {'L', "lonlat2loc", 3, false}, {'l', "loc2lonlat", 1, false},
    {'D', "dms2dec", 4, false},    {'d', "dec2dms", 1, false},
    {'E', "dmmm2dec", 3, false},   {'e', "dec2dmmm", 1, false},
    {'B', "qrb", 4, false},        {'A', "a_sp2a_lp", 1, false},
    {'a', "d_sp2d_lp", 1, false},  {0x8c, "pause", 1, false},
    {0xad, "get_conf", 1, false},
};

const Entry* by_letter(unsigned char c) {
  for (const Entry& e : kTable)
    if (e.letter == c && c != kDumpState && c != 0x8c && c != 0xad) return &e;
  return nullptr;
}
const Entry* by_name(std::string_view n) {
  for (const Entry& e : kTable)
    if (n == e.name) return &e;
  return nullptr;
}

bool blank(char c) { return c == ' ' || c == '\t'; }

// A number as Hamlib's set_pos reads it (a ',' taken for the decimal point), but the whole word and finite.
bool parse_number(std::string word, double& out) {
  for (char& ch : word)
    if (ch == ',') ch = '.';
  char* end = nullptr;
  out = std::strtod(word.c_str(), &end);
  return !word.empty() && end == word.c_str() + word.size() && std::isfinite(out);
}
bool parse_int(const std::string& word, long& out) {
  char* end = nullptr;
  out = std::strtol(word.c_str(), &end, 10);
  return !word.empty() && end == word.c_str() + word.size();
}

// Hamlib's ROT_MOVE_* bits (rotator.h) and their names as `M` takes them.
int direction_of(const std::string& w) {
  struct N {
    const char* name;
    int bit;
  };
  constexpr N names[] = {{"UP", 2},           {"DOWN", 4},     {"LEFT", 8},        {"CCW", 8},
                         {"RIGHT", 16},       {"CW", 16},      {"UP_LEFT", 32},    {"UP_CCW", 32},
                         {"UP_RIGHT", 64},    {"UP_CW", 64},   {"DOWN_LEFT", 128}, {"DOWN_CCW", 128},
                         {"DOWN_RIGHT", 256}, {"DOWN_CW", 256}};
  for (const N& n : names)
    if (w == n.name) return n.bit;
  long v = 0;
  if (parse_int(w, v))
    for (const N& n : names)
      if (v == n.bit) return n.bit;
  return 0;
}

double wrap360(double deg) {
  double a = std::fmod(deg, 360.0);
  if (a < 0) a += 360.0;
  return a;
}
double wrap180(double deg) {
  const double a = wrap360(deg);
  return a > 180.0 ? a - 360.0 : a;
}

}  // namespace

RotctldSession::RotctldSession(Service& service, std::string who) : s_(service), who_(std::move(who)) {
  const xy::XyMount* m = s_.positioner().xy_mount();
  if (m == nullptr)
    throw InputError(fmt::format("rotctld speaks azimuth and elevation: '{}' is not an XY mount",
                                 s_.positioner().description().name));
  min_el_deg_ = units::rad_to_deg(m->description().elevation_limit);
}

std::string RotctldSession::handle(std::string_view line, bool& close) {
  close = false;
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  if (line.size() > kMaxLine) return "RPRT -1\n";
  return command(line, close);
}

int RotctldSession::request(const json& request) {
  int http = 200;
  const json a = s_.submit(request, "rotctld", who_, http);
  if (http != 200) return -hamlib::kInvalid;
  if (a.value("answer", "") == "accepted") return 0;
  return a.value("refused_by", "") == "state" ? -hamlib::kRejected : -hamlib::kInvalid;
}

int RotctldSession::send(CommandKind kind) {
  const Submitted s = s_.submit(Command::of(kind), "rotctld", who_);
  if (s.answer.accepted) return 0;
  return s.answer.by_state() ? -hamlib::kRejected : -hamlib::kInvalid;
}

// One command with its arguments: its values appended to `out` (with `sep`, in the extended form when `ext`),
// `values` set for a getter; the Hamlib code. A direction in degrees goes through the API's request
// (parse_command: its ranges and units, in one place); the commands without arguments go typed.
int RotctldSession::execute(int letter, const std::vector<std::string>& args, bool ext, char sep, std::string& out,
                            bool& values) {
  int code = 0;
  auto submit = [&](const json& r) { return request(r); };
  switch (letter) {
    case 'P': {
      double az = 0, el = 0;
      if (!parse_number(args[0], az) || !parse_number(args[1], el))
        code = -hamlib::kInvalid;
      else
        code = submit({{"command", "point"}, {"args", {{"az_deg", az}, {"el_deg", el}}}});
      break;
    }
    case 'p': {
      values = true;
      const MountDirection d = mount_direction(s_.snapshot().axis, s_.positioner());
      if (!d.actual) {
        code = -hamlib::kNotAvailable;  // the lengths give no direction (a simulated fault)
        break;
      }
      const double az = wrap360(units::rad_to_deg(d.actual->azimuth));
      const double el = units::rad_to_deg(d.actual->elevation);
      out += fmt::format("{}{:.2f}{}{}{:.2f}{}", ext ? "Azimuth: " : "", az, sep,
                         ext ? "Elevation: " : "", el, sep);
      break;
    }
    case 'S':
      // Nothing moves unless the drives are enabled: then there is nothing to stop.
      if (s_.snapshot().summary != SummaryState::kEnabled)
        code = 0;
      else
        code = send(CommandKind::kStop);
      break;
    case 'K': {
      // Parked or on the way: done already (the service refuses a second park while one runs).
      const MotionState m = s_.snapshot().motion;
      if (m == MotionState::kParking || m == MotionState::kParked)
        code = 0;
      else
        code = send(CommandKind::kPark);
      break;
    }
    case 'M': {
      // As Hamlib's own backends do (dummy, ts7400, …): a move is a set_pos to the end of the range in
      // that direction, from where the mount is going; S stops it. An XY mount's azimuth has no end: a
      // quarter turn. The speed is checked (1 … 100, or −1 for "unchanged") but the mount slews at its
      // axes' limits, as the dummy rotator does.
      const int dir = direction_of(args[0]);
      long speed = 0;
      if (dir == 0 || !parse_int(args[1], speed) || !(speed == -1 || (speed >= 1 && speed <= 100))) {
        code = -hamlib::kInvalid;
        break;
      }
      const MountDirection d = mount_direction(s_.snapshot().axis, s_.positioner());
      if (!d.actual || !d.demand) {
        code = -hamlib::kNotAvailable;
        break;
      }
      double az = units::rad_to_deg(d.demand->azimuth), el = units::rad_to_deg(d.demand->elevation);
      if (dir & (2 | 32 | 64)) el = 90.0;
      if (dir & (4 | 128 | 256)) el = min_el_deg_ + 1e-9;  // the limit itself, not a rounding below it
      if (dir & (8 | 32 | 128)) az -= 90.0;
      if (dir & (16 | 64 | 256)) az += 90.0;
      code = submit({{"command", "point"}, {"args", {{"az_deg", wrap360(az)}, {"el_deg", el}}}});
      break;
    }
    case '_':
      values = true;
      out += fmt::format("{}dishmotion {} {} (XY mount){}", ext ? "Info: " : "", kVersion,
                         s_.positioner().description().name, sep);
      break;
    case 's': {
      values = true;
      // Hamlib's ROT_STATUS_* names, in the order of their bits, each followed by a space.
      const Status st = s_.snapshot();
      std::string flags;
      const MountDirection d = mount_direction(st.axis, s_.positioner());
      if (st.moving && d.actual && d.demand) {
        flags += "MOVING ";
        const double daz = wrap180(units::rad_to_deg(d.demand->azimuth - d.actual->azimuth));
        const double del = units::rad_to_deg(d.demand->elevation - d.actual->elevation);
        if (std::abs(daz) > 0.005)
          flags += daz < 0 ? "MOVING_AZ MOVING_LEFT " : "MOVING_AZ MOVING_RIGHT ";
        if (std::abs(del) > 0.005) flags += del > 0 ? "MOVING_EL MOVING_UP " : "MOVING_EL MOVING_DOWN ";
      }
      out += fmt::format("{}{}{}", ext ? "Status flags: " : "", flags, sep);
      break;
    }
    case kDumpState: {
      values = true;
      // The mount's real limits (Hamlib issue #1034: not ±180): every azimuth, from its elevation limit
      // to the zenith. Model 2 is Hamlib's network rotator: what is behind this server is not a backend.
      constexpr double min_az = 0.0, max_az = 360.0, max_el = 90.0;
      if (ext)
        out += fmt::format(
            "rotctld Protocol Ver: 1{0}Rotor Model: 2{0}Minimum Azimuth: {1:.6f}{0}Maximum Azimuth: "
            "{2:.6f}{0}Minimum Elevation: {3:.6f}{0}Maximum Elevation: {4:.6f}{0}South Zero: 0{0}"
            "rot_type=AzEl{0}done{0}",
            sep, min_az, max_az, min_el_deg_, max_el);
      else
        out += fmt::format(
            "1\n2\nmin_az={:.6f}\nmax_az={:.6f}\nmin_el={:.6f}\nmax_el={:.6f}\nsouth_zero=0\n"
            "rot_type=AzEl\ndone\n",
            min_az, max_az, min_el_deg_, max_el);
      break;
    }
    default:
      code = -hamlib::kNotImplemented;
  }
  return code;
}

std::string RotctldSession::command(std::string_view line, bool& close) {
  std::string out;
  std::size_t i = 0;
  // Several commands may share a line (rotctld reads words): each one's reply in turn.
  while (!close) {
    while (i < line.size() && blank(line[i])) ++i;
    if (i >= line.size() || line[i] == '#') break;  // the end, or a comment
    bool ext = false;
    char sep = '\n';
    auto c = static_cast<unsigned char>(line[i]);
    if (c == '+') {
      ext = true;
      ++i;
    } else if (std::ispunct(c) && c != '\\' && c != '_' && c != '#') {
      ext = true;
      sep = static_cast<char>(c);
      ++i;
    }
    if (i >= line.size()) break;  // a prefix alone: rotctld waits for the command
    c = static_cast<unsigned char>(line[i++]);
    const Entry* e = nullptr;
    std::string shown;  // the command as typed, for the unknown-command reply
    if (c == '\\') {
      const std::size_t b = i;
      while (i < line.size() && (std::isalnum(static_cast<unsigned char>(line[i])) || line[i] == '_')) ++i;
      shown = std::string(line.substr(b, i - b));
      e = by_name(shown);
    } else {
      if (c == 'q' || c == 'Q') {
        close = true;
        break;
      }
      e = by_letter(c);
    }
    if (e == nullptr) {
      out += fmt::format("RPRT -{}\n", hamlib::kNotImplemented);
      break;  // the rest of the line cannot be trusted
    }
    std::vector<std::string> args;
    for (int k = 0; k < e->args; ++k) {
      while (i < line.size() && blank(line[i])) ++i;
      const std::size_t b = i;
      while (i < line.size() && !blank(line[i])) ++i;
      if (b == i) break;
      args.emplace_back(line.substr(b, i - b));
    }
    if (ext) {
      out += e->name;
      out += ':';
      for (const std::string& a : args) out += " " + a;
      out += sep;
    }
    int code = 0;
    bool values = false;  // a getter: its values are the reply (no RPRT 0 outside the extended replies)
    if (static_cast<int>(args.size()) < e->args) {
      code = -hamlib::kInvalid;  // rotctld would wait for the missing words on the next line
    } else if (!e->provided) {
      code = -hamlib::kNotAvailable;
    } else {
      code = execute(e->letter, args, ext, sep, out, values);
    }
    // rotctl_parse.c: an error is RPRT -N; success is RPRT 0 after a setter, or after anything in the
    // extended replies; a getter's values are its whole reply otherwise.
    if (code != 0 || ext || !values) out += fmt::format("RPRT {}\n", code);
  }
  return out;
}

}  // namespace dishmotion::service
