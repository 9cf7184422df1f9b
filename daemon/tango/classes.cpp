// The Tango classes DishmotionPositioner and DishmotionArray: their attributes (types, units, formats,
// limits, event criteria), commands (argument types, descriptions) and device factories (docs/tango.md).
// Nothing here needs what Tango 9.3's file database lacks (no pipes, no forwarded attributes).

#include <fmt/format.h>

#include <cmath>

#include "devices.hpp"

namespace dishmotion::tango {

using nlohmann::json;

namespace {

constexpr long kMaxAxes = 64;  // a spectrum's maximum length (Medicina has 7 axes, an XY mount 2)

template <class Device>
class Read : public Tango::Attr {
 public:
  using Method = void (Device::*)(Tango::Attribute&);
  Read(const char* attr_name, long attr_type, Method m)
      : Tango::Attr(attr_name, attr_type, Tango::READ), method_(m) {}
  void read(Tango::DeviceImpl* dev, Tango::Attribute& att) override {
    (static_cast<Device*>(dev)->*method_)(att);
  }

 private:
  Method method_;
};

template <class Device>
class ReadSpectrum : public Tango::SpectrumAttr {
 public:
  using Method = void (Device::*)(Tango::Attribute&);
  ReadSpectrum(const char* attr_name, long attr_type, Method m)
      : Tango::SpectrumAttr(attr_name, attr_type, Tango::READ, kMaxAxes), method_(m) {}
  void read(Tango::DeviceImpl* dev, Tango::Attribute& att) override {
    (static_cast<Device*>(dev)->*method_)(att);
  }

 private:
  Method method_;
};

struct Props {
  const char* label;
  const char* description;
  const char* unit = "";
  const char* format = "";
  const char* min = "";
  const char* max = "";
  const char* abs_change = "";          // a change event when any element moves by this much
  const char* archive_abs_change = "";  // an archive event likewise…
  const char* archive_period_ms = "";   // …or at least this often while it is pushed
};

void describe(Tango::Attr* a, const Props& p) {
  Tango::UserDefaultAttrProp u;
  u.set_label(p.label);
  u.set_description(p.description);
  if (*p.unit) {
    u.set_unit(p.unit);
    u.set_standard_unit(std::string(p.unit) == "mm" ? "0.001" : "1");  // to SI (m); degrees stay degrees
    u.set_display_unit(p.unit);
  }
  if (*p.format) u.set_format(p.format);
  if (*p.min) u.set_min_value(p.min);
  if (*p.max) u.set_max_value(p.max);
  if (*p.abs_change) u.set_event_abs_change(p.abs_change);
  if (*p.archive_abs_change) u.set_archive_event_abs_change(p.archive_abs_change);
  if (*p.archive_period_ms) u.set_archive_event_period(p.archive_period_ms);
  a->set_default_properties(u);
}

// ---- positioner commands ---------------------------------------------------------------------------------

// How a Tango argument becomes the service's args (docs/service.md, "Commands"; docs/tango.md).
enum class ArgKind {
  none,       // DevVoid
  receiver,   // DevString: {"receiver": …}
  object,     // DevString: the service's args as a JSON object ("" for none)
  elevation,  // DevDouble: {"elevation_deg": …}
  on,         // DevBoolean: {"on": …}
  focus,      // DevString: "primary"/"secondary" or a JSON object
};

json parse_object(const std::string& text, const std::string& origin) {
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) return json::object();
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object())
    Tango::Except::throw_exception(
        "DISHMOTION_BAD_ARGUMENT",
        fmt::format("'{}' is not a JSON object of the service's arguments (e.g. {{\"z_mm\": 1.5}})", text),
        origin);
  return j;
}

class ServiceCommand : public Tango::Command {
 public:
  ServiceCommand(const char* cmd_name, const char* service_command, ArgKind kind, const char* in_desc)
      : Tango::Command(cmd_name, type_of(kind), Tango::DEV_STRING, in_desc,
                       "The service's answer, JSON: {\"id\": N, \"answer\": \"accepted\"}"),
        service_command_(service_command),
        kind_(kind) {}

  CORBA::Any* execute(Tango::DeviceImpl* dev, const CORBA::Any& in) override {
    auto* p = static_cast<Positioner*>(dev);
    const std::string origin = fmt::format("{}::{}", dev->get_name(), get_name());
    json args = json::object();
    switch (kind_) {
      case ArgKind::none:
        break;
      case ArgKind::receiver: {
        Tango::DevString s = nullptr;
        extract(in, s);
        args["receiver"] = std::string(s);
        break;
      }
      case ArgKind::object: {
        Tango::DevString s = nullptr;
        extract(in, s);
        args = parse_object(s, origin);
        break;
      }
      case ArgKind::focus: {
        Tango::DevString s = nullptr;
        extract(in, s);
        const std::string text = s;
        if (text.find('{') == std::string::npos)
          args["to"] = text;
        else
          args = parse_object(text, origin);
        break;
      }
      case ArgKind::elevation: {
        Tango::DevDouble v = 0;
        extract(in, v);
        if (!std::isfinite(v))
          Tango::Except::throw_exception("DISHMOTION_BAD_ARGUMENT",
                                         fmt::format("elevation {} deg is not a number in [0, 90]", v),
                                         origin);
        args["elevation_deg"] = v;
        break;
      }
      case ArgKind::on: {
        Tango::DevBoolean v = false;
        extract(in, v);
        args["on"] = static_cast<bool>(v);
        break;
      }
    }
    return insert(Tango::string_dup(p->submit(origin, service_command_, args).c_str()));
  }

 private:
  static Tango::CmdArgType type_of(ArgKind k) {
    switch (k) {
      case ArgKind::none:
        return Tango::DEV_VOID;
      case ArgKind::elevation:
        return Tango::DEV_DOUBLE;
      case ArgKind::on:
        return Tango::DEV_BOOLEAN;
      default:
        return Tango::DEV_STRING;
    }
  }
  std::string service_command_;
  ArgKind kind_;
};

// Submit [command, args JSON]: any other command of the service (program_track, point, track, configure,
// simulate_fault, standby…), as the API takes it.
class SubmitCommand : public Tango::Command {
 public:
  SubmitCommand()
      : Tango::Command("Submit", Tango::DEVVAR_STRINGARRAY, Tango::DEV_STRING,
                       "[command, args]: a command of the service and its args as a JSON object "
                       "(docs/service.md, Commands)",
                       "The service's answer, JSON") {}
  CORBA::Any* execute(Tango::DeviceImpl* dev, const CORBA::Any& in) override {
    const Tango::DevVarStringArray* a = nullptr;
    extract(in, a);
    const std::string origin = fmt::format("{}::Submit", dev->get_name());
    if (a->length() < 1 || a->length() > 2)
      Tango::Except::throw_exception(
          "DISHMOTION_BAD_ARGUMENT",
          fmt::format("Submit takes [command] or [command, args JSON], not {} strings", a->length()), origin);
    const json args = a->length() == 2 ? parse_object(std::string((*a)[1]), origin) : json::object();
    return insert(
        Tango::string_dup(static_cast<Positioner*>(dev)->submit(origin, std::string((*a)[0]), args).c_str()));
  }
};

// ---- array commands --------------------------------------------------------------------------------------

class ArrayCommand : public Tango::Command {
 public:
  ArrayCommand(const char* cmd_name, const char* positioner_command, Tango::CmdArgType in,
               const char* in_desc)
      : Tango::Command(cmd_name, in, Tango::DEVVAR_STRINGARRAY, in_desc,
                       "Each member's answer, \"DEVICE: ANSWER\" (raises when any refused)"),
        positioner_command_(positioner_command),
        in_(in) {}
  CORBA::Any* execute(Tango::DeviceImpl* dev, const CORBA::Any& in) override {
    Tango::DeviceData arg;
    if (in_ == Tango::DEV_STRING) {
      Tango::DevString s = nullptr;
      extract(in, s);
      std::string text(s);
      arg << text;
    } else if (in_ == Tango::DEV_DOUBLE) {
      Tango::DevDouble v = 0;
      extract(in, v);
      arg << v;
    }
    const auto answers = static_cast<Array*>(dev)->all(fmt::format("{}::{}", dev->get_name(), get_name()),
                                                       positioner_command_, arg, in_ != Tango::DEV_VOID);
    auto* out = new Tango::DevVarStringArray();
    out->length(static_cast<CORBA::ULong>(answers.size()));
    for (std::size_t i = 0; i < answers.size(); ++i)
      (*out)[static_cast<CORBA::ULong>(i)] = Tango::string_dup(answers[i].c_str());
    return insert(out);
  }

 private:
  std::string positioner_command_;
  Tango::CmdArgType in_;
};

}  // namespace

// ---- DishmotionPositioner --------------------------------------------------------------------------------

template <>
void PositionerClass::attribute_factory(std::vector<Tango::Attr*>& attrs) {
  using P = Positioner;
  auto add = [&](Tango::Attr* a, const Props& p) {
    describe(a, p);
    attrs.push_back(a);
  };
  add(new Read<P>("MotionState", Tango::DEV_STRING, &P::read_MotionState),
      {"Motion state",
       "The service's motion state: UNCONFIGURED, STARTING, READY, TRACKING, SCANNING, "
       "BEAM_SWITCHING, TRANSFER_TO_PRIMARY, TRANSFER_TO_SECONDARY, PARKING, PARKED, STOPPING"});
  add(new Read<P>("Receiver", Tango::DEV_STRING, &P::read_Receiver),
      {"Receiver", "The receiver the positioner is set up for (empty: none)"});
  add(new Read<P>("Elevation", Tango::DEV_DOUBLE, &P::read_Elevation),
      {"Elevation", "The antenna's elevation the service uses (INVALID quality: unknown)", "deg", "%.4f", "0",
       "90", "0.0001", "0.01", "10000"});
  add(new Read<P>("ElevationTracking", Tango::DEV_BOOLEAN, &P::read_ElevationTracking),
      {"Elevation tracking", "The positions follow the receiver's elevation polynomials"});
  add(new Read<P>("Tracking", Tango::DEV_BOOLEAN, &P::read_Tracking),
      {"Tracking",
       "The motion state is TRACKING (the elevation, a program track or, on an XY mount, a source)"});
  add(new Read<P>("ServiceTime", Tango::DEV_DOUBLE, &P::read_ServiceTime),
      {"Service time", "The service's clock at the last sample, s since 1970 (simulated under --time-scale)",
       "s", "%.3f"});
  add(new ReadSpectrum<P>("AxisNames", Tango::DEV_STRING, &P::read_AxisNames),
      {"Axes", "The axes' names, in the order of the position spectra"});
  add(new ReadSpectrum<P>("DemandPositions", Tango::DEV_DOUBLE, &P::read_DemandPositions),
      {"Demand",
       "Each axis's demanded length, in the order of AxisNames (strokes: the service's /api/v1/axes)", "mm",
       "%.4f", "", "", "0.0001", "0.01", "10000"});
  add(new ReadSpectrum<P>("ActualPositions", Tango::DEV_DOUBLE, &P::read_ActualPositions),
      {"Actual", "Each axis's measured length, in the order of AxisNames", "mm", "%.4f", "", "", "0.0001",
       "0.01", "10000"});
  add(new ReadSpectrum<P>("FollowingErrors", Tango::DEV_DOUBLE, &P::read_FollowingErrors),
      {"Following error",
       "Demand minus actual, per axis, in the order of AxisNames (the service faults beyond "
       "its following_error_mm)",
       "mm", "%.4f", "", "", "0.0001", "0.01", "10000"});
  add(new ReadSpectrum<P>("Offsets", Tango::DEV_DOUBLE, &P::read_Offsets),
      {"Offsets", "Each axis's user plus system offset, in the order of AxisNames (each within ±100 mm)",
       "mm", "%.4f", "", "", "0.0001", "0.01", "10000"});
  add(new ReadSpectrum<P>("PoseNames", Tango::DEV_STRING, &P::read_PoseNames),
      {"Pose coordinates",
       "The names of Pose's elements, each with its unit: x_mm, y_mm, z_mm, theta_x_deg, "
       "theta_y_deg (subreflector) or azimuth_deg, elevation_deg, … (XY mount)"});
  add(new ReadSpectrum<P>("Pose", Tango::DEV_DOUBLE, &P::read_Pose),
      {"Pose",
       "The mechanism's pose from the actual lengths, in the order and units of PoseNames (mm and deg)", "",
       "%.5f", "", "", "0.0001", "0.01", "10000"});
  add(new ReadSpectrum<P>("Faults", Tango::DEV_STRING, &P::read_Faults),
      {"Faults", "Each latched fault, \"name: text\" (the axis, the value and the limit)"});
  add(new ReadSpectrum<P>("Warnings", Tango::DEV_STRING, &P::read_Warnings),
      {"Warnings", "Each warning, \"name: text\""});
}

template <>
void PositionerClass::command_factory() {
  auto add = [&](const char* n, const char* c, ArgKind k, const char* d) {
    command_list.push_back(new ServiceCommand(n, c, k, d));
  };
  add("Enable", "enable", ArgKind::none, "none");
  add("Disable", "disable", ArgKind::none, "none");
  add("Standby", "standby", ArgKind::none, "none");
  add("Reset", "reset", ArgKind::none, "none");
  add("Park", "park", ArgKind::none, "none");
  add("Stop", "stop", ArgKind::none, "none");
  add("Setup", "setup", ArgKind::receiver, "The receiver: KQW, KKC0, KKC1, CCC, CHC, XXP, LLP");
  add("SetElevation", "set_elevation", ArgKind::elevation, "The antenna's elevation, deg, [0, 90]");
  add("SetElevationTracking", "elevation_tracking", ArgKind::on, "true: follow the elevation");
  add("Move", "move", ArgKind::object,
      "JSON: {\"<axis>_mm\": …} or a pose {\"x_mm\", \"y_mm\", \"z_mm\", \"theta_x_deg\", \"theta_y_deg\"}, "
      "optional \"start_utc\"");
  add("SetOffset", "set_offset", ArgKind::object,
      "JSON: {\"kind\": \"user\"|\"system\", \"<axis>_mm\" or \"x_mm\" … \"theta_y_deg\": …}");
  add("ClearOffset", "clear_offset", ArgKind::object,
      "JSON: {\"kind\": \"user\"|\"system\", \"axis\": AXIS|x…theta_y|ALL}");
  add("BeamSwitch", "beam_switch", ArgKind::object,
      "JSON: {\"throw_deg\", \"about\": \"x\"|\"y\", \"dwell_s\", \"cycles\"}");
  add("FocusChange", "focus_change", ArgKind::focus,
      "\"primary\" or \"secondary\", or JSON: {\"to\", \"receiver\"} or {\"to\", \"<axis>_mm\": …}");
  add("Scan", "scan", ArgKind::object,
      "JSON: {\"axis\", \"range_mm\" (or \"range_deg\"), \"duration_s\", \"start_utc\"}");
  command_list.push_back(new SubmitCommand());
}

// ---- DishmotionArray -------------------------------------------------------------------------------------

template <>
void ArrayClass::attribute_factory(std::vector<Tango::Attr*>& attrs) {
  auto* names = new ReadSpectrum<Array>("Positioners", Tango::DEV_STRING, &Array::read_Positioners);
  describe(names, {"Positioners", "The members, as the Positioners property names them"});
  attrs.push_back(names);
  auto* states =
      new ReadSpectrum<Array>("PositionerStates", Tango::DEV_STRING, &Array::read_PositionerStates);
  describe(states, {"Positioner states", "Each member's Tango state, in the order of Positioners"});
  attrs.push_back(states);
}

template <>
void ArrayClass::command_factory() {
  auto add = [&](const char* n, const char* c, Tango::CmdArgType t, const char* d) {
    command_list.push_back(new ArrayCommand(n, c, t, d));
  };
  add("EnableAll", "Enable", Tango::DEV_VOID, "none");
  add("DisableAll", "Disable", Tango::DEV_VOID, "none");
  add("ResetAll", "Reset", Tango::DEV_VOID, "none");
  add("SetupAll", "Setup", Tango::DEV_STRING, "The receiver, for every member");
  add("ParkAll", "Park", Tango::DEV_VOID, "none");
  add("StopAll", "Stop", Tango::DEV_VOID, "none");
}

// ---- both ------------------------------------------------------------------------------------------------

template <class Device>
void DeviceClassOf<Device>::device_factory(const Tango::DevVarStringArray* names) {
  for (CORBA::ULong i = 0; i < names->length(); ++i) {
    auto* d = new Device(this, std::string((*names)[i]));
    device_list.push_back(d);
    // Pogo's idiom: with a Tango database the device is exported under its name; without one (file or
    // -nodb), the name must be given so that tango://HOST:PORT/NAME#dbase=no finds it.
    if (Tango::Util::_UseDb && !Tango::Util::_FileDb)
      export_device(d);
    else
      export_device(d, d->get_name().c_str());
  }
}

template class DeviceClassOf<Positioner>;
template class DeviceClassOf<Array>;

}  // namespace dishmotion::tango
