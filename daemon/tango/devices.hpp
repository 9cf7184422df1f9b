// DishmotionDS, the Tango Controls device server of dishmotion (docs/tango.md): its two classes.
//
// DishmotionPositioner: one device per antenna, a client of that antenna's dishmotiond (HTTP for commands,
// the WebSocket stream for everything it shows). The service is the one truth: what a device keeps is its
// connection and the last status the stream brought, nothing it decides itself.
// DishmotionArray: a set of positioner devices (any server, any host) commanded together through a
// Tango::Group, its state the most severe of theirs, a refusal reported with the antenna that refused.
#pragma once

#include <tango.h>

#include <atomic>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "../api_client.hpp"
#include "dishmotion/core/text.hpp"

namespace dishmotion::tango {

/// Every string this server hands Tango (reasons, origins, Status) is the service's UTF-8 as Latin-1.
inline std::string latin1(std::string_view utf8) { return to_latin1(utf8); }

// What the service said last, in the device's terms (units as the API gives them: mm, degrees).
struct View {
  bool link = false;            // the stream is up
  std::string link_error;       // why it is not (names the URL)
  std::string summary, motion;  // the service's summary and motion states
  std::string receiver;         // "" when none
  std::optional<double> elevation_deg;
  bool elevation_tracking = false;
  double time = 0;  // the service's clock, s since 1970 (its simulated clock under --time-scale)
  std::vector<std::string> axes;
  std::vector<double> demand_mm, actual_mm, error_mm, offset_mm;
  std::vector<std::string> pose_names;  // keys of the service's pose, e.g. x_mm … theta_y_deg
  std::vector<double> pose;
  std::vector<std::string> faults, warnings;  // "name: text", the text naming the value and the limit
  std::vector<std::string> fault_names, warning_names;  // their names, as the stream's samples list them
};

// The Tango state of a view (docs/tango.md, "States"): UNKNOWN without the stream, FAULT, DISABLE (DISABLED,
// OFFLINE), STANDBY, and when ENABLED: ALARM with a warning, MOVING in a transient motion state, else ON.
Tango::DevState state_of(const View& v);
// The Status text: the state's reason, motion state, receiver, elevation, faults and warnings.
std::string status_of(const View& v, const std::string& url);

class Positioner : public TANGO_BASE_CLASS {
 public:
  Positioner(Tango::DeviceClass* cls, const std::string& name);
  ~Positioner() override;
  void init_device() override;
  void delete_device() override;
  Tango::DevState dev_state() override;
  Tango::ConstDevString dev_status() override;
  void read_attr_hardware(std::vector<long>& attrs) override;

  // The attributes (the names are the Tango ones).
  void read_MotionState(Tango::Attribute& a);
  void read_Receiver(Tango::Attribute& a);
  void read_Elevation(Tango::Attribute& a);
  void read_ElevationTracking(Tango::Attribute& a);
  void read_Tracking(Tango::Attribute& a);
  void read_AxisNames(Tango::Attribute& a);
  void read_DemandPositions(Tango::Attribute& a);
  void read_ActualPositions(Tango::Attribute& a);
  void read_FollowingErrors(Tango::Attribute& a);
  void read_Offsets(Tango::Attribute& a);
  void read_PoseNames(Tango::Attribute& a);
  void read_Pose(Tango::Attribute& a);
  void read_Faults(Tango::Attribute& a);
  void read_Warnings(Tango::Attribute& a);
  void read_ServiceTime(Tango::Attribute& a);

  // A command to the service: its answer as JSON text when accepted; DevFailed DISHMOTION_<CODE> (the
  // service's refusal code: STATE, STROKE, ARGUMENT, …) with its reason when refused or malformed,
  // DISHMOTION_BAD_REQUEST for another HTTP error, DISHMOTION_NO_SERVICE when it does not answer.
  std::string submit(const std::string& origin, const std::string& command, const nlohmann::json& args);

 private:
  void on_message(const nlohmann::json& m);
  void on_link(bool up, const std::string& why);
  void refresh();       // GET /api/v1/status into the view (after an event)
  void publish();       // the view to the attributes' buffers and their change/archive events
  void require_link();  // DevFailed DISHMOTION_NO_SERVICE unless the stream is up
  void show(Tango::Attribute& a, std::vector<double>& values);  // a spectrum of shown_, dated
  void show(Tango::Attribute& a, const std::vector<std::string>& names, std::vector<Tango::DevString>& ptrs);
  void copy_shown();  // view_ → shown_ (under the device's monitor)

  std::string url_, token_file_;
  std::string token_error_;
  std::unique_ptr<api::Client> client_;
  std::unique_ptr<api::Stream> stream_;
  std::atomic<bool> stopping_{false};

  std::mutex mutex_;  // guards view_ (the stream's thread writes it)
  View view_;

  // What the attributes show: written under the device's monitor only (reads, and the stream's pushes take
  // it), so that Tango may keep pointers into it while it sends a value.
  View shown_;
  timeval tv_{};  // shown_.time, as the values' date
  Tango::DevState pushed_state_ = Tango::UNKNOWN;
  std::string pushed_status_, status_;
  std::string s_motion_, s_receiver_;
  Tango::DevString p_motion_ = nullptr, p_receiver_ = nullptr;
  Tango::DevDouble d_elevation_ = 0, d_time_ = 0;
  Tango::DevBoolean b_tracking_ = false, b_elevation_tracking_ = false;
  std::vector<Tango::DevString> p_axes_, p_pose_names_, p_faults_, p_warnings_;
};

class Array : public TANGO_BASE_CLASS {
 public:
  Array(Tango::DeviceClass* cls, const std::string& name);
  ~Array() override;
  void init_device() override;
  void delete_device() override;
  Tango::DevState dev_state() override;
  Tango::ConstDevString dev_status() override;

  void read_Positioners(Tango::Attribute& a);
  void read_PositionerStates(Tango::Attribute& a);

  // One positioner command on every member, in parallel. Every answer as "DEVICE: ANSWER" when all
  // accepted; otherwise DevFailed whose first error says how many accepted and each further one names the
  // device that refused and its reason (the members that accepted are carrying it out).
  std::vector<std::string> all(const std::string& origin, const std::string& command,
                               const Tango::DeviceData& argument, bool with_argument);

 private:
  struct Member {
    std::string name;
    Tango::DevState state = Tango::UNKNOWN;
    std::string status;
  };
  std::vector<Member> poll();  // each member's state and status now

  std::vector<std::string> names_;  // as given in the Positioners property
  std::vector<std::string> fqdn_;   // as the group reaches them
  std::unique_ptr<Tango::Group> group_;
  std::string status_;
  std::vector<std::string> s_names_, s_states_;
  std::vector<Tango::DevString> p_names_, p_states_;
};

// A device class, one per process (Tango's DeviceClass singletons): its attributes, commands and devices
// (classes.cpp).
template <class Device>
class DeviceClassOf : public Tango::DeviceClass {
 public:
  static DeviceClassOf* instance(const char* class_name) {
    static DeviceClassOf* only = nullptr;
    if (!only) {
      std::string n(class_name);
      only = new DeviceClassOf(n);  // Tango's to keep, for the process's life
    }
    return only;
  }
  void attribute_factory(std::vector<Tango::Attr*>& attrs) override;
  void command_factory() override;
  void device_factory(const Tango::DevVarStringArray* names) override;

 private:
  explicit DeviceClassOf(std::string& class_name) : Tango::DeviceClass(class_name) {}
};

using PositionerClass = DeviceClassOf<Positioner>;
using ArrayClass = DeviceClassOf<Array>;

// The server's own endpoint (from -ORBendPoint giop:tcp:HOST:PORT), to name its own devices without a
// database; empty when none was given.
struct OwnEndpoint {
  std::string host, port;
};
OwnEndpoint& own_endpoint();

}  // namespace dishmotion::tango
