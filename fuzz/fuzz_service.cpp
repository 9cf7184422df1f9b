// libFuzzer targets for what the service parses from its clients, chosen at compile time by
// DISHMOTION_FUZZ_SERVICE (fuzz/CMakeLists.txt). Each target holds one service (or controller) for the whole
// run, in a state directory of its own on /dev/shm where there is one (the record's fsyncs are then cheap),
// and feeds it every input:
//   1 command_json  a JSON body → parse_command (both positioners) → Controller::submit, then a period of
//                   the loop: a parse is accepted or refused with an Error, an answer is accepted or has a
//                   refusal code and a reason, and the loop's guard never refuses what the command side took;
//   2 api           "METHOD TARGET\n\nBODY" → service::route (the query strings, the command bodies, every
//                   read): every answer has a status, and every error the one shape {code, reason};
//   3 mscu          a sequence of register reads and writes on the Medicina MSCU (the Modbus front's
//                   handler): the MSCU answers 0 or a Modbus exception, never throws;
//   4 rotctld       lines of Hamlib's rotctld protocol on the RPA: every reply is framed, never throws.
// Anything else (an exception escaping, a crash, a leak, undefined behaviour, a hang) is a finding.

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include <unistd.h>

#include "dishmotion/core/error.hpp"
#include "dishmotion/presets.hpp"
#include "dishmotion/service/api.hpp"
#include "dishmotion/service/controller.hpp"
#include "dishmotion/service/mscu.hpp"
#include "dishmotion/service/rotctld.hpp"
#include "dishmotion/service/service.hpp"

namespace dm = dishmotion;
namespace ds = dishmotion::service;

namespace {

[[noreturn, maybe_unused]] void finding(const std::string& what) {
  std::fprintf(stderr, "finding: %s\n", what.c_str());
  std::abort();
}

[[maybe_unused]] std::string state_dir(const char* name) {
  const std::filesystem::path base =
      std::filesystem::exists("/dev/shm") ? std::filesystem::path("/dev/shm") : std::filesystem::temp_directory_path();
  const std::filesystem::path d = base / ("dishmotion-fuzz-" + std::string(name) + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(d);
  return d.string();
}

// A started service on `preset`, enabled, for the process's life (its directory removed at exit).
[[maybe_unused]] ds::Service& service(const char* preset) {
  struct Held {
    std::string dir;
    std::unique_ptr<ds::Service> s;
    explicit Held(const char* preset) : dir(state_dir(preset)) {
      ds::ServiceConfig c;
      c.preset = preset;
      c.state_dir = dir;
      // The simulated clock 100 times real time (a command's answer comes from the loop within a tenth of a
      // millisecond rather than ten, so that a long run reaches 10⁶ inputs in an hour or two) and a sample
      // every 10 s of it (the longest interval allowed): the record grows by 10 rows a second of the run, and
      // the commands still move the simulated axes.
      c.time_scale = 100.0;
      c.controller.telemetry_interval = 10.0;
      s = std::make_unique<ds::Service>(c);
      s->start();
      int http = 0;
      (void)s->submit({{"command", "set_elevation"}, {"args", {{"elevation_deg", 45.0}}}}, "fuzz", "seed", http);
      (void)s->submit({{"command", "enable"}}, "fuzz", "seed", http);
    }
    ~Held() {
      s->stop();
      s.reset();
      std::filesystem::remove_all(dir);
    }
  };
  static Held held(preset);
  return *held.s;
}

#if DISHMOTION_FUZZ_SERVICE == 1
struct Loop {
  ds::Controller c;
  double t = 1.7e9;
  std::uint64_t id = 1;
  explicit Loop(dm::operations::Positioner q) : c(std::move(q), ds::ControllerConfig{}, 1.7e9) {}
  void send(ds::CommandKind k) { (void)c.submit(ds::Command::of(k), id++, t); }
  void step(int n) {
    for (int k = 0; k < n; ++k) c.step(t += 0.01);
    ds::Event e;
    while (c.next_event(e)) {
      // A set point the loop refuses after the command side accepted it: the command side's defect.
      if (e.kind == ds::Event::Kind::kFault && std::string_view(e.text).starts_with("set point refused"))
        finding(e.text);
    }
    ds::Sample s;
    while (c.next_sample(s)) {
    }
  }
  void keep_enabled() {
    ds::cmd::SetElevation el;
    el.elevation = 0.8;
    (void)c.submit(el, id++, t);
    const ds::Status s = c.status();
    if (s.summary == ds::SummaryState::kFault) send(ds::CommandKind::kStandby);
    if (s.summary != ds::SummaryState::kEnabled) send(ds::CommandKind::kEnable), step(3);
  }
};

void one(Loop& l, const nlohmann::json& body) {
  std::optional<ds::Command> cmd;
  try {
    cmd = ds::parse_command(body, l.c.positioner());
  } catch (const dm::Error&) {
    return;  // refused by the parser, with its reason: expected
  }
  if (cmd->kind() == ds::CommandKind::kSimulateFault) return;  // faults on purpose are not the parser's
  l.keep_enabled();
  const ds::Answer a = l.c.submit(*cmd, l.id++, l.t);
  if (!a.accepted && (a.code == ds::Refusal::kNone || a.reason.empty()))
    finding("a refusal without its code or reason: " + body.dump());
  if (a.accepted && a.code != ds::Refusal::kNone) finding("accepted with a refusal code: " + body.dump());
  l.step(2);
}
#endif

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
#if DISHMOTION_FUZZ_SERVICE == 1
  static Loop medicina(dm::presets::medicina_positioner());
  static Loop rpa(dm::presets::rpa_positioner());
  const nlohmann::json body = nlohmann::json::parse(text, nullptr, false);
  if (body.is_discarded()) return 0;
  one(medicina, body);
  one(rpa, body);
#elif DISHMOTION_FUZZ_SERVICE == 2
  ds::Service& s = service("medicina");
  const std::size_t line = text.find('\n');
  const std::string_view head = text.substr(0, line);
  const std::size_t space = head.find(' ');
  const std::string_view body = line == std::string_view::npos ? std::string_view() : text.substr(line + 1);
  ds::ApiRequest r{head.substr(0, space), space == std::string_view::npos ? "/" : head.substr(space + 1), body,
                   size % 2 == 0, true, "fuzz"};
  const ds::ApiReply out = ds::route(s, r);
  if (out.status < 200 || out.status > 599) finding("status " + std::to_string(out.status));
  if (out.status >= 400) {
    const nlohmann::json e = nlohmann::json::parse(out.body, nullptr, false);
    if (!e.is_object() || !e.contains("code") || !e.contains("reason") || !e["code"].is_string() ||
        e["code"].get<std::string>().empty())
      finding("an error without the one shape: " + out.body);
  }
#elif DISHMOTION_FUZZ_SERVICE == 3
  static ds::Mscu m(service("medicina"), "fuzz");
  // Each operation: 1 byte (even: read, odd: write), 2 bytes address (from 448: below, in and above the
  // map), 1 byte count, then for a write `count` registers of 2 bytes.
  std::size_t k = 0;
  std::uint16_t regs[256];
  while (k + 4 <= size) {
    const bool write = (data[k] & 1U) != 0;
    const int address = 448 + ((data[k + 1] | (data[k + 2] << 8)) % 400);
    const int count = data[k + 3];
    k += 4;
    int rc = 0;
    if (write) {
      int n = 0;
      for (; n < count && k + 2 <= size; ++n, k += 2) regs[n] = static_cast<std::uint16_t>(data[k] | (data[k + 1] << 8));
      rc = m.write(address, regs, n);
    } else {
      rc = m.read(address, count, regs);
    }
    if (rc != 0 && rc != ds::Mscu::kIllegalAddress && rc != ds::Mscu::kIllegalValue)
      finding("MSCU answered " + std::to_string(rc));
  }
#elif DISHMOTION_FUZZ_SERVICE == 4
  static ds::RotctldSession r(service("rpa"), "fuzz");
  std::string_view rest = text;
  while (!rest.empty()) {
    const std::size_t nl = rest.find('\n');
    const std::string_view line = rest.substr(0, nl);
    bool close = false;
    const std::string reply = r.handle(line.substr(0, ds::RotctldSession::kMaxLine + 1), close);
    if (!reply.empty() && reply.back() != '\n') finding("an unframed reply to '" + std::string(line) + "'");
    if (nl == std::string_view::npos) break;
    rest.remove_prefix(nl + 1);
  }
#else
#error "DISHMOTION_FUZZ_SERVICE must name a target (fuzz/CMakeLists.txt)"
#endif
  return 0;
}
