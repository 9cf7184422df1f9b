// The HAL back-end (hal_hardware.hpp): a userspace HAL component whose pins the loop reads and writes.
#include "dishmotion/hal/hal_hardware.hpp"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <vector>

#include "dishmotion/core/units.hpp"

#if DISHMOTION_HAVE_HAL
#define ULAPI 1
extern "C" {
#include <hal.h>
#include <rtapi.h>
}
#include <sys/ipc.h>
#include <sys/shm.h>
#endif

namespace dishmotion::hal {

#if !DISHMOTION_HAVE_HAL

bool hal_built() { return false; }

std::unique_ptr<service::Hardware> make_hal_hardware(const operations::Positioner&, const HalOptions&) {
  throw InputError(
      "this dishmotiond was built without LinuxCNC's HAL (install linuxcnc-uspace-dev: scripts/setup.sh, then "
      "build again)");
}

#else

bool hal_built() { return true; }

namespace {

using service::DriveReading;
using service::DriveStatus;
using service::SetPoint;

// HAL's shared memory, created by the first HAL program (halrun, halcmd, rtapi_app): its key is "HAL" and
// the version, as LinuxCNC's hal_priv.h has it (HAL_KEY 0x48414C32).
constexpr key_t kHalKey = 0x48414C32;

// The pins, in HAL's shared memory (hal_malloc): HAL points each at its signal's value when it is linked.
struct AxisPins {
  hal_float_t* pos_cmd;
  hal_float_t* vel_cmd;
  hal_bit_t* enable;
  hal_float_t* pos_fb;
  hal_bit_t* fault_in;
  hal_bit_t* pos_lim;
  hal_bit_t* neg_lim;
  hal_float_t* current_in;
  hal_float_t* temperature_in;
};
struct Pins {
  hal_bit_t* estop_in;
  hal_bit_t* enabled;
  hal_bit_t* fault;
  hal_bit_t* watchdog;
  hal_float_t* heartbeat_in;
  AxisPins axis[motion::kMaxAxes];
};

class HalHardware final : public service::Hardware {
 public:
  HalHardware(const operations::Positioner& p, const HalOptions& o) : o_(o), n_(static_cast<int>(p.axes().size())) {
    if (n_ > motion::kMaxAxes) throw InputError(fmt::format("HAL: {} axes, at most {}", n_, motion::kMaxAxes));
    if (shmget(kHalKey, 0, 0) < 0)
      throw InputError(fmt::format(
          "HAL is not running (no HAL shared memory): start it first, for example scripts/hal-sim.sh "
          "packaging/hal/sim-{}.hal (the simulated plant), or your machine's HAL file with halrun",
          p.xy_mount() ? "rpa" : "medicina"));
    comp_ = hal_init(o.component.c_str());
    if (comp_ < 0)
      throw InputError(fmt::format("HAL: cannot make the component '{}' (error {}): is a component of that name loaded "
                              "already (a dishmotiond that died: halcmd unload {})?",
                              o.component, comp_, o.component));
    try {
      pins_ = static_cast<Pins*>(hal_malloc(sizeof(Pins)));
      if (pins_ == nullptr) throw InputError("HAL: out of shared memory for the pins");
      const char* c = o.component.c_str();
      pin_bit(HAL_IN, &pins_->estop_in, fmt::format("{}.estop-in", c));
      pin_bit(HAL_OUT, &pins_->enabled, fmt::format("{}.enabled", c));
      pin_bit(HAL_OUT, &pins_->fault, fmt::format("{}.fault", c));
      pin_bit(HAL_OUT, &pins_->watchdog, fmt::format("{}.watchdog", c));
      pin_float(HAL_IN, &pins_->heartbeat_in, fmt::format("{}.heartbeat-in", c));
      for (int i = 0; i < n_; ++i) {
        const auto I = static_cast<std::size_t>(i);
        const operations::Axis& a = p.axes()[I];
        const std::string base = fmt::format("{}.{}", c, a.name);
        AxisPins& q = pins_->axis[I];
        pin_float(HAL_OUT, &q.pos_cmd, base + ".motor-pos-cmd");
        pin_float(HAL_OUT, &q.vel_cmd, base + ".motor-vel-cmd");
        pin_bit(HAL_OUT, &q.enable, base + ".amp-enable-out");
        pin_float(HAL_IN, &q.pos_fb, base + ".motor-pos-fb");
        pin_bit(HAL_IN, &q.fault_in, base + ".amp-fault-in");
        pin_bit(HAL_IN, &q.pos_lim, base + ".pos-lim-sw-in");
        pin_bit(HAL_IN, &q.neg_lim, base + ".neg-lim-sw-in");
        pin_float(HAL_IN, &q.current_in, base + ".current-in");
        pin_float(HAL_IN, &q.temperature_in, base + ".temperature-in");
        // Not measured until something drives them (a linked signal's value replaces it).
        *q.current_in = std::numeric_limits<double>::quiet_NaN();
        *q.temperature_in = std::numeric_limits<double>::quiet_NaN();
        switches_.push_back(service::switch_positions(a, p.drive_of(a).actuator));
      }
      // The e-stop chain closed until HAL says otherwise only when nothing drives the pin: an unwired
      // estop-in is a wiring error the integrator sees at once (the service starts in emergency stop).
      *pins_->estop_in = false;
      if (hal_ready(comp_) < 0) throw InputError(fmt::format("HAL: component '{}' could not be made ready", o.component));
      if (o.link_signals) link();
      // The command follows the feedback until the axes are enabled (no jump when a position loop starts).
      for (int i = 0; i < n_; ++i) *pins_->axis[static_cast<std::size_t>(i)].pos_cmd = *pins_->axis[static_cast<std::size_t>(i)].pos_fb;
      last_heartbeat_ = *pins_->heartbeat_in;
    } catch (...) {
      hal_exit(comp_);
      throw;
    }
  }
  ~HalHardware() override {
    deactivate();
    hal_exit(comp_);
  }
  HalHardware(const HalHardware&) = delete;
  HalHardware& operator=(const HalHardware&) = delete;

  int axes() const override { return n_; }
  void activate() override { set_enabled(true); }
  void deactivate() override { set_enabled(false); }
  void error() override { set_enabled(false); }
  void recover() override { set_enabled(false); }
  void faulted(bool on) override { *pins_->fault = on; }

  void read(double now, DriveReading* out) override {
    // The heartbeat: unchanged for heartbeat_periods periods, the HAL side is gone (its servo thread stopped,
    // or HAL was unloaded): every axis's link is lost.
    const double hb = *pins_->heartbeat_in;
    if (hb != last_heartbeat_) {
      last_heartbeat_ = hb;
      missed_ = 0;
    } else if (missed_ < std::numeric_limits<int>::max()) {
      ++missed_;
    }
    const bool alive = o_.heartbeat_periods <= 0 || missed_ < o_.heartbeat_periods;
    const double dt = now - last_now_;
    for (int i = 0; i < n_; ++i) {
      const auto I = static_cast<std::size_t>(i);
      const AxisPins& q = pins_->axis[I];
      DriveReading& r = out[I];
      const double x = units::mm_to_m(*q.pos_fb);
      r.speed = dt > 0 && last_now_ > 0 ? (x - last_position_[I]) / dt : 0.0;
      r.position = x;
      last_position_[I] = x;
      r.current = *q.current_in;  // NaN: not measured
      r.torque = std::numeric_limits<double>::quiet_NaN();
      r.temperature = units::celsius_to_kelvin(*q.temperature_in);
      r.limits.prelimit_positive = *q.pos_lim;
      r.limits.prelimit_negative = *q.neg_lim;
      r.limits.final_positive = r.limits.final_negative = false;
      r.status = !alive          ? DriveStatus::kLinkLost
                 : *q.fault_in ? DriveStatus::kFault
                 : enabled_    ? DriveStatus::kEnabled
                               : DriveStatus::kDisabled;
    }
    estop_ = !*pins_->estop_in;
    last_now_ = now;
    // The service's own heartbeat, every period, for HAL's watchdog.
    *pins_->watchdog = !*pins_->watchdog;
  }

  void write(const SetPoint* sp) override {
    for (int i = 0; i < n_; ++i) {
      const AxisPins& q = pins_->axis[static_cast<std::size_t>(i)];
      *q.pos_cmd = units::m_to_mm(sp[i].position);
      *q.vel_cmd = units::m_to_mm(sp[i].velocity);
    }
  }

  bool emergency_stop() const override { return estop_; }
  service::SwitchPositions switches(int axis) const override { return switches_[static_cast<std::size_t>(axis)]; }
  double warm(double) const override {
    double sink = *pins_->heartbeat_in;
    for (int i = 0; i < n_; ++i) sink += *pins_->axis[static_cast<std::size_t>(i)].pos_fb;
    return sink;
  }

 private:
  void pin_bit(hal_pin_dir_t dir, hal_bit_t** pin, const std::string& name) {
    if (hal_pin_bit_newf(dir, pin, comp_, "%s", name.c_str()) < 0) throw InputError("HAL: cannot make pin " + name);
    names_.push_back(name);
  }
  void pin_float(hal_pin_dir_t dir, hal_float_t** pin, const std::string& name) {
    if (hal_pin_float_newf(dir, pin, comp_, "%s", name.c_str()) < 0) throw InputError("HAL: cannot make pin " + name);
    names_.push_back(name);
  }
  // Each pin to the signal named like it without the component's prefix, where that signal exists (HAL
  // refuses the others: no such signal, or an output pin on a signal that has a writer already).
  void link() {
    const std::size_t prefix = o_.component.size() + 1;
    const int level = rtapi_get_msg_level();
    rtapi_set_msg_level(RTAPI_MSG_NONE);  // a signal that does not exist is not an error here
    for (const std::string& pin : names_) (void)hal_link(pin.c_str(), pin.substr(prefix).c_str());
    rtapi_set_msg_level(level);
  }
  void set_enabled(bool on) {
    enabled_ = on;
    *pins_->enabled = on;
    for (int i = 0; i < n_; ++i) {
      AxisPins& q = pins_->axis[static_cast<std::size_t>(i)];
      *q.enable = on;
      if (!on) {
        *q.pos_cmd = *q.pos_fb;  // while off, the command follows the feedback
        *q.vel_cmd = 0.0;
      }
    }
  }

  HalOptions o_;
  int n_ = 0;
  int comp_ = -1;
  Pins* pins_ = nullptr;
  std::vector<std::string> names_;
  std::vector<service::SwitchPositions> switches_;
  bool enabled_ = false, estop_ = false;
  double last_heartbeat_ = 0.0, last_now_ = 0.0;
  int missed_ = 0;
  std::array<double, motion::kMaxAxes> last_position_{};
};

}  // namespace

std::unique_ptr<service::Hardware> make_hal_hardware(const operations::Positioner& p, const HalOptions& o) {
  return std::make_unique<HalHardware>(p, o);
}

#endif

}  // namespace dishmotion::hal
