// `dishmotion ctl …`: the client of dishmotiond's HTTP API (docs/service.md), and `dishmotion telemetry
// export`: the record's telemetry as CSV or JSON, read from the state directory. A front: the arguments
// become the API's JSON (units in the names, as the API takes them), the answers become text or --json.

#include <fmt/format.h>

#include <chrono>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <thread>

#include "api_client.hpp"
#include "commands.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/service/record.hpp"
#include "dishmotion/sky/time.hpp"
#include "output.hpp"

namespace dishmotion::cli {
namespace {

using nlohmann::json;

// The ctl's settings and how it prints; the requests are api::Client's (daemon/api_client.hpp, shared with
// the INDI driver and the Tango device server).
struct Client {
  std::string url = "http://127.0.0.1:8470";
  std::string token_file;
  bool json_out = false;

  // A client for one request: reads need no token (unless the service requires one); commands do.
  api::Client connect(bool with_token) const {
    std::string token;
    if (with_token) {
      const std::string path =
          token_file.empty() ? (std::filesystem::path("dishmotion-state") / "token").string() : token_file;
      try {
        token = api::read_token(path);
      } catch (const std::exception& e) {
        throw InputError(fmt::format("{} (--token-file names it)", e.what()));
      }
    }
    try {
      return api::Client(url, token, std::chrono::seconds(30));
    } catch (const std::invalid_argument& e) {
      throw InputError(fmt::format("--url: {}", e.what()));
    }
  }

  json get(const std::string& target) const {
    try {
      return connect(false).get(target);
    } catch (const api::Unreachable&) {
      throw;
    } catch (const std::runtime_error& e) {  // a status other than 200
      throw InputError(e.what());
    }
  }

  int command(const std::string& name, const json& args) const {
    const api::Answer a = connect(true).command(name, args);
    if (json_out) {
      std::cout << a.body.dump() << "\n";
    } else if (a.body.contains("answer")) {
      std::cout << fmt::format("{} {}: {}{}{}\n", name, a.id >= 0 ? fmt::format("#{}", a.id) : "",
                               a.accepted ? "accepted" : "rejected", a.code.empty() ? "" : " [" + a.code + "]",
                               a.reason.empty() ? "" : " (" + a.reason + ")");
    } else {
      std::cout << fmt::format("{}: HTTP {}: {}\n", name, a.http_status, a.reason);
    }
    if (a.http_status >= 400) return kUsage;
    return a.accepted ? kOk : kLimit;  // a rejected command exits 3
  }
};

void print_status(const json& s) {
  std::cout << fmt::format(
      "{} / {}   receiver {}   elevation {}{}\n", s["summary_state"].get<std::string>(),
      s["motion_state"].get<std::string>(), s["receiver"].is_null() ? "-" : s["receiver"].get<std::string>(),
      s["elevation_deg"].is_null() ? "unknown" : fmt::format("{:.3f}°", s["elevation_deg"].get<double>()),
      s["elevation_tracking"].get<bool>() ? " (tracking)" : "");
  std::cout << fmt::format("  {:<4} {:>11} {:>11} {:>9} {:>9} {:>8} {:>8}  {}\n", "axis", "demand mm",
                           "actual mm", "error mm", "mm/s", "A", "°C", "drive");
  for (const json& a : s["axes"])
    std::cout << fmt::format("  {:<4} {:>11.4f} {:>11.4f} {:>9.4f} {:>9.4f} {:>8.3f} {:>8.2f}  {}{}\n",
                             a["name"].get<std::string>(), a["demand_mm"].get<double>(),
                             a["actual_mm"].get<double>(), a["error_mm"].get<double>(),
                             a["speed_mm_s"].get<double>(), a["current_a"].get<double>(),
                             a["winding_temperature_c"].get<double>(), a["drive_status"].get<std::string>(),
                             a["limit_switches"].empty() ? "" : " " + a["limit_switches"].dump());
  const json& pose = s["pose"];
  if (pose.is_object() && pose.contains("azimuth_deg"))
    std::cout << fmt::format(
        "  pointing  azimuth {:.4f}°  elevation {:.4f}°  (from the actuators' lengths)\n",
        pose["azimuth_deg"].get<double>(), pose["elevation_deg"].get<double>());
  else if (pose.is_object())
    std::cout << fmt::format("  pose  x {:.4f}  y {:.4f}  z {:.4f} mm  θx {:.5f}°  θy {:.5f}°\n",
                             pose["x_mm"].get<double>(), pose["y_mm"].get<double>(),
                             pose["z_mm"].get<double>(), pose["theta_x_deg"].get<double>(),
                             pose["theta_y_deg"].get<double>());
  if (!s["faults"].empty()) std::cout << "  faults: " << s["faults"].dump() << "\n";
  if (!s["warnings"].empty()) std::cout << "  warnings: " << s["warnings"].dump() << "\n";
}

// "AX=1.5" pairs → {"AX_mm": 1.5}; the virtual rotations in degrees ("theta_x=0.01" → "theta_x_deg"); a key
// that names its unit already ("z_mm=2") is passed as it is.
json axis_values(const std::vector<std::string>& pairs, const char* what) {
  json args = json::object();
  for (const std::string& p : pairs) {
    const auto eq = p.find('=');
    if (eq == std::string::npos) throw InputError(fmt::format("{} '{}': write AXIS=MM (AX=1.5)", what, p));
    const std::string v = p.substr(eq + 1);
    char* end = nullptr;
    const double x = std::strtod(v.c_str(), &end);
    if (v.empty() || *end != '\0' || !std::isfinite(x))
      throw InputError(fmt::format("{} '{}': '{}' is not a number of mm", what, p, v));
    const std::string key = p.substr(0, eq);
    const bool has_unit = key.ends_with("_mm") || key.ends_with("_deg");
    args[has_unit ? key : key + (key == "theta_x" || key == "theta_y" ? "_deg" : "_mm")] = x;
  }
  return args;
}

}  // namespace

void add_service_commands(CLI::App& app, Action& action) {
  auto client = std::make_shared<Client>();
  CLI::App* ctl = app.add_subcommand("ctl", "control a running dishmotiond over its API (docs/service.md)");
  ctl->add_option("--url", client->url, "the service's address")->capture_default_str();
  ctl->add_option("--token-file", client->token_file, "the API token (default: dishmotion-state/token)");
  ctl->add_flag("--json", client->json_out, "print the API's JSON");
  ctl->require_subcommand(1);
  auto simple = [&](const char* name, const char* command, const char* help) {
    ctl->add_subcommand(name, help)->callback([&action, client, command] {
      action = [client, command] { return client->command(command, json::object()); };
    });
  };
  simple("enable", "enable", "connect and enable the drives");
  simple("disable", "disable", "disable the drives (brakes)");
  simple("standby", "standby", "disconnect the drives (leaves FAULT)");
  simple("reset", "reset", "leave FAULT once the cause is gone");
  simple("park", "park", "every axis to its park position, in the safe order");
  simple("stop", "stop", "every axis to rest within its deceleration limit");

  ctl->add_subcommand("status", "summary and motion state, every axis")->callback([&action, client] {
    action = [client] {
      const json s = client->get("/api/v1/status");
      if (client->json_out)
        std::cout << s.dump() << "\n";
      else
        print_status(s);
      return int{kOk};
    };
  });
  auto* events = ctl->add_subcommand("events", "the record's events since an id (times in UTC; --json: seconds since 1970)");
  auto since = std::make_shared<long>(0);
  events->add_option("--since", *since, "event id")->capture_default_str();
  events->callback([&action, client, since] {
    action = [client, since] {
      const json ev = client->get(fmt::format("/api/v1/events?since={}", *since));
      if (client->json_out) {
        std::cout << ev.dump() << "\n";
      } else {
        for (const json& e : ev)
          std::cout << fmt::format(
              "{:>6} {} {:<10} {}{}\n", e["id"].get<long>(),
              sky::format_utc(sky::from_unix_seconds(e["time"].get<double>())),
              e["kind"].get<std::string>(), e["text"].get<std::string>(),
              e.contains("completion") ? " [" + e["completion"].get<std::string>() + "]" : "");
      }
      return int{kOk};
    };
  });
  auto* watch = ctl->add_subcommand("watch", "print the status every second until interrupted");
  auto count = std::make_shared<int>(0);
  watch->add_option("--count", *count, "stop after this many (0: never)");
  watch->callback([&action, client, count] {
    action = [client, count] {
      for (int i = 0; *count == 0 || i < *count; ++i) {
        if (i) std::this_thread::sleep_for(std::chrono::seconds(1));
        const json s = client->get("/api/v1/status");
        if (client->json_out)
          std::cout << s.dump() << std::endl;
        else
          print_status(s), std::cout << std::endl;
      }
      return int{kOk};
    };
  });
  auto* setup = ctl->add_subcommand("setup", "move to a receiver's positions at the current elevation");
  auto receiver = std::make_shared<std::string>();
  setup->add_option("receiver", *receiver, "KQW, KKC0, KKC1, CCC, CHC, XXP, LLP")->required();
  setup->callback([&action, client, receiver] {
    action = [client, receiver] { return client->command("setup", {{"receiver", *receiver}}); };
  });
  auto* move = ctl->add_subcommand("move", "synchronised move of axes: move AX=1.5 AZ1=-2 (mm)");
  auto pairs = std::make_shared<std::vector<std::string>>();
  move->add_option("axes", *pairs, "AXIS=MM …")->required();
  move->callback([&action, client, pairs] {
    action = [client, pairs] { return client->command("move", axis_values(*pairs, "move")); };
  });
  auto* offset = ctl->add_subcommand(
      "offset",
      "set offsets: offset AX=0.1 z=2 theta_x=0.01 [--system] (mm, virtual rotations in °); "
      "clear: offset --clear AX|z|ALL");
  auto system = std::make_shared<bool>(false);
  auto clear = std::make_shared<std::string>();
  auto opairs = std::make_shared<std::vector<std::string>>();
  offset->add_option("axes", *opairs, "AXIS=MM …");
  offset->add_flag("--system", *system, "system offsets (default: user)");
  offset->add_option("--clear", *clear, "clear an axis's offset, or ALL");
  offset->callback([&action, client, system, clear, opairs] {
    action = [client, system, clear, opairs] {
      const std::string kind = *system ? "system" : "user";
      if (!clear->empty()) return client->command("clear_offset", {{"kind", kind}, {"axis", *clear}});
      json args = axis_values(*opairs, "offset");
      args["kind"] = kind;
      return client->command("set_offset", args);
    };
  });
  auto* elevation = ctl->add_subcommand("elevation", "the elevation source: elevation DEG");
  auto el = std::make_shared<double>(0);
  elevation->add_option("elevation_deg", *el, "degrees")->required();
  elevation->callback([&action, client, el] {
    action = [client, el] { return client->command("set_elevation", {{"elevation_deg", *el}}); };
  });
  auto* track = ctl->add_subcommand("track", "elevation tracking: track on|off");
  auto onoff = std::make_shared<std::string>();
  track->add_option("state", *onoff, "on or off")->required()->check(CLI::IsMember({"on", "off"}));
  track->callback([&action, client, onoff] {
    action = [client, onoff] { return client->command("elevation_tracking", {{"on", *onoff == "on"}}); };
  });
  auto* bs = ctl->add_subcommand("beam-switch", "beam switching by the mirror");
  auto bsa = std::make_shared<json>(json::object());
  auto throw_deg = std::make_shared<double>(0.05), dwell = std::make_shared<double>(5.0);
  auto cycles = std::make_shared<int>(1);
  auto about = std::make_shared<std::string>("x");
  bs->add_option("--throw-deg", *throw_deg, "± throw about the primary focus")->capture_default_str();
  bs->add_option("--dwell-s", *dwell, "on source at each end")->capture_default_str();
  bs->add_option("--cycles", *cycles, "cycles")->capture_default_str();
  bs->add_option("--about", *about, "x or y")->capture_default_str();
  bs->callback([&action, client, throw_deg, dwell, cycles, about] {
    action = [=] {
      return client->command(
          "beam_switch",
          {{"throw_deg", *throw_deg}, {"dwell_s", *dwell}, {"cycles", *cycles}, {"about", *about}});
    };
  });
  auto* fc = ctl->add_subcommand("focus-change", "focus-change primary|secondary [--receiver R]");
  auto to = std::make_shared<std::string>();
  auto fr = std::make_shared<std::string>();
  fc->add_option("to", *to, "primary or secondary")
      ->required()
      ->check(CLI::IsMember({"primary", "secondary"}));
  fc->add_option("--receiver", *fr, "the receiver to end on");
  fc->callback([&action, client, to, fr] {
    action = [=] {
      json args = {{"to", *to}};
      if (!fr->empty()) args["receiver"] = *fr;
      return client->command("focus_change", args);
    };
  });
  auto* scan = ctl->add_subcommand(
      "scan",
      "a focus scan: scan AXIS --range-mm R --duration-s T (AXIS: an axis or x, y, z, theta_x, theta_y)");
  auto sax = std::make_shared<std::string>();
  auto range = std::make_shared<double>(0), range_deg = std::make_shared<double>(0),
       duration = std::make_shared<double>(0);
  scan->add_option("axis", *sax, "axis")->required();
  auto* rmm = scan->add_option("--range-mm", *range, "range, centred on the present position");
  auto* rdeg = scan->add_option("--range-deg", *range_deg, "range of a virtual rotation (theta_x, theta_y)");
  rmm->excludes(rdeg);
  scan->add_option("--duration-s", *duration, "at constant speed")->required();
  scan->callback([&action, client, sax, range, range_deg, duration, rdeg] {
    const bool deg = rdeg->count() > 0;
    action = [=] {
      json args = {{"axis", *sax}, {"duration_s", *duration}};
      if (deg)
        args["range_deg"] = *range_deg;
      else
        args["range_mm"] = *range;
      return client->command("scan", args);
    };
  });
  auto* point = ctl->add_subcommand("point", "an XY mount: slew to a direction, point AZ_DEG EL_DEG");
  auto az = std::make_shared<double>(0), pel = std::make_shared<double>(0);
  point->add_option("az_deg", *az, "azimuth, from North through East [deg]")->required();
  point->add_option("el_deg", *pel, "elevation [deg]")->required();
  point->callback([&action, client, az, pel] {
    action = [=] { return client->command("point", {{"az_deg", *az}, {"el_deg", *pel}}); };
  });
  auto* follow = ctl->add_subcommand("follow", "an XY mount: track an ICRS source, follow RA_DEG DEC_DEG");
  auto ra = std::make_shared<double>(0), dec = std::make_shared<double>(0),
       fdur = std::make_shared<double>(0);
  follow->add_option("ra_deg", *ra, "right ascension [deg]")->required();
  follow->add_option("dec_deg", *dec, "declination [deg]")->required();
  follow->add_option("--duration-s", *fdur, "how long (default: as long as one track holds)");
  follow->callback([&action, client, ra, dec, fdur] {
    action = [=] {
      json args = {{"ra_deg", *ra}, {"dec_deg", *dec}};
      if (*fdur > 0) args["duration_s"] = *fdur;
      return client->command("track", args);
    };
  });
  auto* fault = ctl->add_subcommand("fault", "simulated faults: fault AXIS KIND on|off");
  auto fax = std::make_shared<std::string>(), fkind = std::make_shared<std::string>(),
       fon = std::make_shared<std::string>();
  fault->add_option("axis", *fax, "axis (ALL for every axis)")->required();
  fault
      ->add_option("kind", *fkind,
                   "drive_fault, encoder_freeze, overtemperature, stuck, prelimit, emergency_stop, link_loss")
      ->required();
  fault->add_option("state", *fon, "on or off")->required()->check(CLI::IsMember({"on", "off"}));
  fault->callback([&action, client, fax, fkind, fon] {
    action = [=] {
      return client->command("simulate_fault", {{"axis", *fax}, {"kind", *fkind}, {"on", *fon == "on"}});
    };
  });

  // `dishmotion telemetry export`: straight from the record (the service need not run).
  CLI::App* tel = app.add_subcommand("telemetry", "the service's recorded telemetry");
  tel->require_subcommand(1);
  CLI::App* ex = tel->add_subcommand("export", "telemetry over a time range as CSV or JSON");
  struct Export {
    std::string state_dir = "dishmotion-state", from, to, axes, csv;
    bool json_out = false;
  };
  auto e = std::make_shared<Export>();
  ex->add_option("--state-dir", e->state_dir, "the service's state directory")->capture_default_str();
  ex->add_option("--from", e->from, "start, ISO 8601 UTC (2026-12-16T10:00:00) or seconds since 1970")
      ->required();
  ex->add_option("--to", e->to, "end, the same")->required();
  ex->add_option("--axes", e->axes, "comma-separated axes (default: all)");
  ex->add_option("--csv", e->csv, "write CSV to this file");
  ex->add_flag("--json", e->json_out, "JSON on stdout");
  ex->callback([&action, e] {
    action = [e] {
      auto parse_time = [](const std::string& s, const char* what) {
        return sky::parse_unix_time(s, fmt::format("--{}", what));
      };
      const double t_from = parse_time(e->from, "from"), t_to = parse_time(e->to, "to");
      if (!(t_to >= t_from)) throw InputError(fmt::format("--to {} is before --from {}", e->to, e->from));
      const std::string path = (std::filesystem::path(e->state_dir) / "record.sqlite").string();
      if (!std::filesystem::exists(path))
        throw InputError(fmt::format("{}: no record here (--state-dir)", path));
      service::SqliteStore store(path);
      std::vector<std::string> axes;
      for (std::size_t p = 0; p <= e->axes.size() && !e->axes.empty();) {
        const std::size_t c = std::min(e->axes.find(',', p), e->axes.size());
        if (c > p) axes.push_back(e->axes.substr(p, c - p));
        p = c + 1;
      }
      // Page by page (the record's bounded reads): the memory of a page, whatever the span.
      service::TelemetryQuery q;
      q.from = t_from;
      q.to = t_to;
      q.axes = axes;
      std::ofstream file;
      const bool to_file = !(e->json_out || e->csv.empty());
      if (to_file) {
        file.open(e->csv);
        if (!file) throw InputError(fmt::format("{}: cannot write", e->csv));
        file << service::telemetry_csv_header();
      } else {
        std::cout << "[";
      }
      std::size_t n = 0;
      do {
        const service::TelemetryPage page = store.telemetry(q);
        for (const json& r : page.rows) {
          if (to_file)
            file << service::telemetry_csv_row(r);
          else
            std::cout << (n ? "," : "") << r.dump();
          ++n;
        }
        q.after = page.next;
      } while (!q.after.empty());
      if (!to_file) {
        std::cout << "]\n";
        return int{kOk};
      }
      file.close();
      if (!file) throw InputError(fmt::format("{}: the write failed", e->csv));
      std::cout << fmt::format("{} rows to {}\n", n, e->csv);
      return int{kOk};
    };
  });
}

}  // namespace dishmotion::cli
