// indi_dishmotion: an INDI telescope driver (libindi, Debian's libindi-dev 1.9) for an XY mount served by
// dishmotiond (docs/protocols.md). A client of the service's HTTP API, nothing more: every motion is a
// service command, every reading comes from /api/v1/status (one truth); what it keeps is its connection
// settings and the last target a client asked for (to re-engage tracking).
//
// INDI's conventions (inditelescope.h, libastro.h): EQUATORIAL_EOD_COORD in hours and degrees of date,
// HORIZONTAL_COORD (AZ, ALT) in degrees, azimuth from North through East (the service's convention). The
// conversions between the two are INDI's own (libnova, through INDI::HorizontalToEquatorial), at the
// service's clock and site, for display; a GOTO with tracking hands the catalogue position
// (INDI::ObservedToJ2000: J2000, within 0.02" of ICRS) to the service's `track`, which follows it with ERFA.

#include <libindi/indicom.h>
#include <libindi/inditelescope.h>
#include <libindi/libastro.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "api_client.hpp"

using nlohmann::json;

namespace {

double julian_date(double unix_seconds) { return unix_seconds / 86400.0 + 2440587.5; }

}  // namespace

class DishmotionXY : public INDI::Telescope {
 public:
  DishmotionXY() {
    setVersion(0, 1);
    setTelescopeConnection(CONNECTION_NONE);
  }

  const char* getDefaultName() override { return "Dishmotion XY"; }

  bool initProperties() override {
    INDI::Telescope::initProperties();
    SetTelescopeCapability(TELESCOPE_CAN_GOTO | TELESCOPE_CAN_ABORT | TELESCOPE_CAN_PARK |
                               TELESCOPE_CAN_CONTROL_TRACK | TELESCOPE_HAS_LOCATION,
                           0);
    const char* url = std::getenv("DISHMOTION_URL");
    const char* token = std::getenv("DISHMOTION_TOKEN_FILE");
    IUFillText(&ServiceT[0], "URL", "Service URL", url ? url : "http://127.0.0.1:8470");
    IUFillText(&ServiceT[1], "TOKEN_FILE", "Token file", token ? token : "dishmotion-state/token");
    IUFillTextVector(&ServiceTP, ServiceT, 2, getDeviceName(), "DISHMOTION_SERVICE", "dishmotiond",
                     MAIN_CONTROL_TAB, IP_RW, 60, IPS_IDLE);
    IUFillNumber(&HorizontalN[0], "AZ", "Azimuth (deg)", "%10.6m", 0, 360, 0, 0);
    IUFillNumber(&HorizontalN[1], "ALT", "Altitude (deg)", "%10.6m", -90, 90, 0, 0);
    IUFillNumberVector(&HorizontalNP, HorizontalN, 2, getDeviceName(), "HORIZONTAL_COORD", "Horizontal",
                       MAIN_CONTROL_TAB, IP_RW, 60, IPS_IDLE);
    setDefaultPollingPeriod(250);
    addDebugControl();
    return true;
  }

  void ISGetProperties(const char* dev) override {
    INDI::Telescope::ISGetProperties(dev);
    defineProperty(&ServiceTP);
  }

  bool updateProperties() override {
    INDI::Telescope::updateProperties();
    if (isConnected())
      defineProperty(&HorizontalNP);
    else
      deleteProperty(HorizontalNP.name);
    return true;
  }

  bool ISNewText(const char* dev, const char* name, char* texts[], char* names[], int n) override {
    if (dev && std::string(dev) == getDeviceName() && std::string(name) == ServiceTP.name) {
      IUUpdateText(&ServiceTP, texts, names, n);
      ServiceTP.s = IPS_OK;
      IDSetText(&ServiceTP, nullptr);
      return true;
    }
    return INDI::Telescope::ISNewText(dev, name, texts, names, n);
  }

  bool ISNewNumber(const char* dev, const char* name, double values[], char* names[], int n) override {
    if (dev && std::string(dev) == getDeviceName() && std::string(name) == HorizontalNP.name) {
      double az = HorizontalN[0].value, alt = HorizontalN[1].value;
      for (int i = 0; i < n; ++i) {
        if (std::string(names[i]) == "AZ") az = values[i];
        if (std::string(names[i]) == "ALT") alt = values[i];
      }
      std::string why;
      if (command({{"command", "point"}, {"args", {{"az_deg", az}, {"el_deg", alt}}}}, why)) {
        HorizontalNP.s = IPS_BUSY;
        TrackState = SCOPE_SLEWING;
        have_target_ = false;
        LOGF_INFO("Slewing to AZ %.4f ALT %.4f", az, alt);
      } else {
        HorizontalNP.s = IPS_ALERT;
        LOGF_ERROR("Refused by dishmotiond: %s", why.c_str());
      }
      IDSetNumber(&HorizontalNP, nullptr);
      return true;
    }
    return INDI::Telescope::ISNewNumber(dev, name, values, names, n);
  }

 protected:
  bool Connect() override {
    std::string token;
    try {
      token = dishmotion::api::read_token(ServiceT[1].text);
      // A connection per request, each bounded (the service's limits apply to a driver as to any client).
      client_ = std::make_unique<dishmotion::api::Client>(ServiceT[0].text, token, std::chrono::seconds(10));
    } catch (const std::exception& e) {
      LOGF_ERROR("%s (DISHMOTION_SERVICE)", e.what());
      return false;
    }
    json config;
    if (!get("/api/v1/config", config)) return false;
    if (config.value("kind", "") != "xy") {
      LOGF_ERROR("dishmotiond at %s runs '%s', not an XY mount", ServiceT[0].text,
                 config.value("positioner", "?").c_str());
      return false;
    }
    // The site is the service's (its sky tracks are computed there).
    const json& m = config["xy_mount"];
    site_.latitude = m.value("latitude_deg", 0.0);
    site_.longitude = std::fmod(m.value("longitude_deg", 0.0) + 360.0, 360.0);
    site_.elevation = 0.0;
    LocationN[LOCATION_LATITUDE].value = site_.latitude;
    LocationN[LOCATION_LONGITUDE].value = site_.longitude;
    LocationNP.s = IPS_OK;
    IDSetNumber(&LocationNP, nullptr);
    LOGF_INFO("Connected to dishmotiond at %s: %s", ServiceT[0].text,
              config.value("positioner", "?").c_str());
    SetTimer(getCurrentPollingPeriod());
    return true;
  }

  bool Disconnect() override { return true; }

  bool updateLocation(double latitude, double longitude, double) override {
    // The service's site is the truth; a client's differing location is reported, not taken.
    if (std::abs(latitude - site_.latitude) > 1e-4 ||
        std::abs(std::fmod(longitude - site_.longitude + 540.0, 360.0) - 180.0) > 1e-4) {
      LOGF_WARN("The site is dishmotiond's (lat %.5f, lon %.5f); %.5f, %.5f is not taken", site_.latitude,
                site_.longitude, latitude, longitude);
      return false;
    }
    return true;
  }

  bool ReadScopeStatus() override {
    json s;
    if (!get("/api/v1/status", s)) return false;
    const json& pose = s["pose"];
    if (!pose.is_object()) {
      LOG_ERROR("dishmotiond gives no direction (the actuator lengths are outside the mount's geometry)");
      return false;
    }
    INDI::IHorizontalCoordinates hor{std::fmod(pose["azimuth_deg"].get<double>() + 360.0, 360.0),
                                     pose["elevation_deg"].get<double>()};
    const std::string motion = s.value("motion_state", "");
    const bool moving = s.value("moving", false);
    const double daz =
        std::fmod(pose.value("demand_azimuth_deg", hor.azimuth) - hor.azimuth + 540.0, 360.0) - 180.0;
    const double del = pose.value("demand_elevation_deg", hor.altitude) - hor.altitude;
    const bool on_target = std::hypot(daz * std::cos(hor.altitude * M_PI / 180), del) < 0.01;
    HorizontalN[0].value = hor.azimuth;
    HorizontalN[1].value = hor.altitude;
    if (motion == "PARKED") {
      if (TrackState != SCOPE_PARKED) SetParked(true);
    } else if (motion == "PARKING") {
      TrackState = SCOPE_PARKING;
    } else if (motion == "TRACKING") {
      TrackState = on_target ? SCOPE_TRACKING : SCOPE_SLEWING;
    } else {
      TrackState = moving ? SCOPE_SLEWING : SCOPE_IDLE;
    }
    if (HorizontalNP.s == IPS_BUSY && !moving && motion != "TRACKING") HorizontalNP.s = IPS_OK;
    IDSetNumber(&HorizontalNP, nullptr);
    INDI::IEquatorialCoordinates eq{};
    INDI::HorizontalToEquatorial(&hor, &site_, julian_date(s.value("time", 0.0)), &eq);
    NewRaDec(eq.rightascension, eq.declination);
    return true;
  }

  bool Goto(double ra, double dec) override {
    target_ = {ra, dec};
    have_target_ = true;
    std::string why;
    bool ok;
    // ON_COORD_SET: TRACK (CoordS[0], slew then track) or SLEW (then stop), INDI's convention.
    const bool track = CoordS[0].s == ISS_ON;
    if (track) {
      INDI::IEquatorialCoordinates j2000{};
      INDI::ObservedToJ2000(&target_, julian_date(service_time()), &j2000);
      ok = command({{"command", "track"},
                    {"args", {{"ra_deg", j2000.rightascension * 15.0}, {"dec_deg", j2000.declination}}}},
                   why);
    } else {
      INDI::IHorizontalCoordinates hor{};
      INDI::EquatorialToHorizontal(&target_, &site_, julian_date(service_time()), &hor);
      ok =
          command({{"command", "point"}, {"args", {{"az_deg", hor.azimuth}, {"el_deg", hor.altitude}}}}, why);
    }
    if (!ok) {
      LOGF_ERROR("Refused by dishmotiond: %s", why.c_str());
      return false;
    }
    TrackState = SCOPE_SLEWING;
    LOGF_INFO("Slewing to RA %.5f h DEC %.5f°%s", ra, dec, track ? ", then tracking" : "");
    return true;
  }

  bool SetTrackEnabled(bool enabled) override {
    std::string why;
    if (enabled) {
      if (!have_target_) {
        LOG_WARN("Tracking engages with the next GOTO (no target yet)");
        return true;
      }
      INDI::IEquatorialCoordinates j2000{};
      INDI::ObservedToJ2000(&target_, julian_date(service_time()), &j2000);
      if (!command({{"command", "track"},
                    {"args", {{"ra_deg", j2000.rightascension * 15.0}, {"dec_deg", j2000.declination}}}},
                   why)) {
        LOGF_ERROR("Refused by dishmotiond: %s", why.c_str());
        return false;
      }
      return true;
    }
    if (TrackState == SCOPE_TRACKING || TrackState == SCOPE_SLEWING)
      return command({{"command", "stop"}}, why);
    return true;
  }

  bool Abort() override {
    std::string why;
    have_target_ = false;
    if (!command({{"command", "stop"}}, why)) {
      LOGF_ERROR("Refused by dishmotiond: %s", why.c_str());
      return false;
    }
    return true;
  }

  bool Park() override {
    std::string why;
    if (!command({{"command", "park"}}, why)) {
      LOGF_ERROR("Refused by dishmotiond: %s", why.c_str());
      return false;
    }
    TrackState = SCOPE_PARKING;
    LOG_INFO("Parking (the stow at the zenith)");
    return true;
  }

  bool UnPark() override {
    SetParked(false);  // the mount stays where it is until the next GOTO
    return true;
  }

 private:
  double service_time() {
    json s;
    return get("/api/v1/status", s) ? s.value("time", 0.0) : 0.0;
  }

  bool get(const std::string& path, json& out) {
    if (!client_) return false;
    try {
      out = client_->get(path);
      return true;
    } catch (const std::exception& e) {
      LOGF_ERROR("%s", e.what());
      return false;
    }
  }

  bool command(const json& c, std::string& why) {
    if (!client_) {
      why = "not connected";
      return false;
    }
    try {
      const auto a =
          client_->command(c.value("command", ""), c.contains("args") ? c["args"] : json::object());
      if (a.accepted) return true;
      why = a.code.empty() ? a.reason : fmt::format("[{}] {}", a.code, a.reason);
    } catch (const std::exception& e) {
      why = e.what();
    }
    return false;
  }

  IText ServiceT[2]{};
  ITextVectorProperty ServiceTP{};
  INumber HorizontalN[2]{};
  INumberVectorProperty HorizontalNP{};
  std::unique_ptr<dishmotion::api::Client> client_;
  INDI::IGeographicCoordinates site_{0, 0, 0};
  INDI::IEquatorialCoordinates target_{0, 0};
  bool have_target_ = false;
};

// libindidriver's main() and its ISGetProperties/ISNew* dispatch find the device through this instance.
static std::unique_ptr<DishmotionXY> telescope(new DishmotionXY());
