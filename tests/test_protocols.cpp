// The protocol fronts' meaning without their sockets (service/rotctld.hpp, service/mscu.hpp), on an
// in-process Service on its simulated clock: the MSCU's time and register layout against DISCOS's own structs
// as the compiler lays them out (x86-64, natural alignment), its reset sequence, rotctld's replies, and
// random input to both (never an exception, never a reply out of the protocol).

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <filesystem>
#include <random>
#include <thread>

#include "dishmotion/service/mscu.hpp"
#include "dishmotion/service/rotctld.hpp"
#include "dishmotion/service/service.hpp"

using namespace dishmotion;
using namespace dishmotion::service;

namespace {

// DISCOS's structs (MedMinorServoProtocol.hpp), written again here from the spec: what the compiler makes of
// them is the layout DISCOS sends as raw memory.
struct SetPos {
  std::uint64_t time, id;
  std::uint32_t mode, conf;
  double pos[5];
  std::uint8_t escs, enable, acknowledge, speed_enable;
  std::uint32_t dummy;
  double vel[5];
};
struct SetPosAnswer {
  std::uint64_t time, id;
  std::uint32_t returned, error;
};
struct AxisStatus {
  std::uint32_t enable, state;
  double pos;
};
struct StatusBlock {
  std::uint64_t time, id;
  std::uint8_t system_status, system_warning, pfr_status, sr_status;
  std::uint32_t status, mode, conf;
  std::uint8_t escs, enable, acknowledge, speed_enable;
  std::uint32_t dummy;
  AxisStatus axis[5];
};
static_assert(sizeof(SetPos) == 112 && sizeof(SetPosAnswer) == 24 && sizeof(StatusBlock) == 120);
static_assert(offsetof(SetPos, escs) == 64 && offsetof(SetPos, vel) == 72 &&
              offsetof(StatusBlock, axis) == 40);

// Days from 1970-01-01 of a Gregorian date (H. Hinnant's days_from_civil), independent of the code under
// test.
long days_from_civil(long y, unsigned m, unsigned d) {
  y -= m <= 2;
  const long era = (y >= 0 ? y : y - 399) / 400;
  const unsigned yoe = static_cast<unsigned>(y - era * 400);
  const unsigned doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + static_cast<long>(doe) - 719468;
}

struct TempService {
  std::string dir;
  std::unique_ptr<Service> s;
  explicit TempService(const std::string& preset) {
    dir =
        (std::filesystem::temp_directory_path() / fmt::format("dm-proto-{}-{}", preset, ::getpid())).string();
    std::filesystem::remove_all(dir);
    ServiceConfig c;
    c.preset = preset;
    c.state_dir = dir;
    c.time_scale = 20.0;
    s = std::make_unique<Service>(c);
    s->start();
  }
  ~TempService() {
    s->stop();
    s.reset();
    std::filesystem::remove_all(dir);
  }
  nlohmann::json command(const nlohmann::json& c) {
    int http = 0;
    return s->submit(c, "test", "gtest", http);
  }
  template <class Pred>
  bool wait(Pred p, double seconds = 20) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < end) {
      if (p(s->status())) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }
};

std::array<std::uint16_t, 56> registers(const SetPos& p) {
  std::array<std::uint16_t, 56> r{};
  std::uint8_t b[112];
  std::memcpy(b, &p, sizeof b);
  for (int k = 0; k < 56; ++k)
    r[static_cast<std::size_t>(k)] = static_cast<std::uint16_t>(b[2 * k] | (b[2 * k + 1] << 8));
  return r;
}
template <class T>
T from_registers(const std::uint16_t* r) {
  std::uint8_t b[sizeof(T)];
  for (std::size_t k = 0; k < sizeof(T) / 2; ++k) {
    b[2 * k] = static_cast<std::uint8_t>(r[k] & 0xff);
    b[2 * k + 1] = static_cast<std::uint8_t>(r[k] >> 8);
  }
  T t;
  std::memcpy(&t, b, sizeof t);
  return t;
}

}  // namespace

TEST(Mscu, TicksSince1601AgainstTheCalendar) {
  // 1601-01-01 is 134 774 days before 1970 (and DISCOS's ACS epoch 1582-10-15 6653 days before 1601).
  EXPECT_EQ(days_from_civil(1601, 1, 1), -134774);
  EXPECT_EQ(days_from_civil(1601, 1, 1) - days_from_civil(1582, 10, 15), 6653);
  EXPECT_EQ(unix_to_mscu_ticks(0.0), 134774ULL * 86400ULL * 10000000ULL);
  EXPECT_EQ(
      unix_to_mscu_ticks(static_cast<double>(days_from_civil(2026, 12, 16)) * 86400.0 + 0.5),
      (134774ULL + static_cast<std::uint64_t>(days_from_civil(2026, 12, 16))) * 864000000000ULL + 5000000ULL);
  // Any 64-bit value a client writes is a time: 1601 itself, and the far end, without overflow.
  EXPECT_DOUBLE_EQ(mscu_ticks_to_unix(0), -11644473600.0);
  EXPECT_NEAR(mscu_ticks_to_unix(~0ULL), 1.8446744073709552e12 - 11644473600.0, 1e-3 * 1.8e12);
  EXPECT_EQ(unix_to_mscu_ticks(-2e10), 0u);
  EXPECT_EQ(unix_to_mscu_ticks(std::nan("")), 0u);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> t(0.0, 4.1e9);  // 1970 … 2100
  for (int k = 0; k < 100000; ++k) {
    const double x = t(rng);
    // Half a tick of rounding, and the double's own step at x (0.5 µs in 2100).
    const double ulp = std::nextafter(x, 1e300) - x;
    EXPECT_NEAR(mscu_ticks_to_unix(unix_to_mscu_ticks(x)), x, 0.5e-7 + 2 * ulp) << x;
  }
}

TEST(Mscu, DiscosResetAndSetPositionInItsOwnLayout) {
  TempService t("medicina");
  Mscu m(*t.s, "gtest");
  std::array<std::uint16_t, 60> reg{};
  auto status = [&] {
    EXPECT_EQ(m.read(Mscu::kStatus, 60, reg.data()), 0);
    return from_registers<StatusBlock>(reg.data());
  };
  auto answer = [&] {
    std::array<std::uint16_t, 12> a{};
    EXPECT_EQ(m.read(Mscu::kAnswer, 12, a.data()), 0);
    return from_registers<SetPosAnswer>(a.data());
  };
  SetPos cmd{};
  cmd.mode = 1;
  cmd.conf = 2;
  cmd.escs = 1;
  auto send = [&](std::uint8_t enable, std::uint8_t ack) {
    cmd.id = answer().id + 1;
    cmd.time = unix_to_mscu_ticks(t.s->now());
    cmd.enable = enable;
    cmd.acknowledge = ack;
    const auto r = registers(cmd);
    EXPECT_EQ(m.write(Mscu::kSetPosition, r.data(), 56), 0);
    const SetPosAnswer a = answer();
    EXPECT_EQ(a.id, cmd.id);  // processed at once: the ID echoed
    EXPECT_EQ(a.returned, 1u);
    return a.error;
  };
  EXPECT_EQ(status().system_status, mscu_status::kSystemBlock);
  EXPECT_NEAR(mscu_ticks_to_unix(status().time), t.s->now(), 0.5);
  EXPECT_EQ(send(0, 0), 0u);
  EXPECT_EQ(status().system_status, mscu_status::kSystemBlock);
  EXPECT_EQ(send(1, 0), 0u);
  EXPECT_EQ(status().system_status, mscu_status::kInterlock);
  EXPECT_EQ(send(1, 1), 0u);
  // The reset and the enable are the loop's (a period or two; longer on a loaded machine).
  ASSERT_TRUE(t.wait([](const nlohmann::json& st) { return st["summary_state"] == "ENABLED"; }));
  EXPECT_EQ(send(1, 0), 0u);
  const StatusBlock s = status();
  EXPECT_EQ(s.system_status, mscu_status::kSecondary);
  EXPECT_EQ(s.mode, 1u);
  EXPECT_EQ(s.conf, 2u);
  EXPECT_EQ(s.escs, 1);
  EXPECT_EQ(t.s->status()["summary_state"], "ENABLED");
  // A set position: the five secondary axes in mm, reached.
  const double target[5] = {12.5, -7.25, 3.0, 2.0, 1.0};
  std::memcpy(cmd.pos, target, sizeof target);
  EXPECT_EQ(send(1, 0), 0u);
  // Reached and at rest; with no receiver set up the positioner stays UNCONFIGURED (however the two set
  // positions above and here fall in the loop's periods).
  ASSERT_TRUE(t.wait([&](const nlohmann::json& st) {
    if (st["moving"].get<bool>() || !st["active_command"].is_null()) return false;
    for (int k = 0; k < 5; ++k)
      if (std::abs(st["axes"][static_cast<std::size_t>(k)]["actual_mm"].get<double>() - target[k]) > 0.005)
        return false;
    return true;
  })) << t.s->status().dump();
  EXPECT_EQ(t.s->status()["motion_state"], "UNCONFIGURED");
  const StatusBlock at = status();
  for (int k = 0; k < 5; ++k) {
    EXPECT_NEAR(at.axis[k].pos, target[k], 0.005) << k;
    EXPECT_EQ(at.axis[k].enable, 1u);
    // The same reading a moment later (the axis still settling by nanometres).
    EXPECT_NEAR(at.axis[k].pos, t.s->status()["axes"][static_cast<std::size_t>(k)]["actual_mm"].get<double>(),
                1e-4);
  }
  // Outside a stroke, NaN, a bad mode: error 1, nothing moves.
  cmd.pos[0] = 80.001;
  EXPECT_EQ(send(1, 0), Mscu::kErrorValue);
  cmd.pos[0] = std::nan("");
  EXPECT_EQ(send(1, 0), Mscu::kErrorValue);
  cmd.pos[0] = target[0];
  cmd.mode = 7;
  EXPECT_EQ(send(1, 0), Mscu::kErrorValue);
  EXPECT_NEAR(status().axis[0].pos, target[0], 0.005);
}

TEST(Mscu, RandomRequestsNeverThrowAndAnswerInTheProtocol) {
  TempService t("medicina");
  Mscu m(*t.s, "gtest");
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> addr(0, 1000), count(-2, 130), word(0, 65535), pick(0, 3);
  std::array<std::uint16_t, 200> buf{};
  for (int k = 0; k < 20000; ++k) {
    int a = addr(rng), n = count(rng);
    if (pick(rng) == 0) a = Mscu::kSetPosition, n = pick(rng) ? 56 : n;
    for (auto& w : buf) w = static_cast<std::uint16_t>(word(rng));
    const bool inside = n >= 1 && a >= Mscu::kFirst && a + n <= Mscu::kEnd;
    if (k % 2) {
      const int e = m.read(a, n, buf.data());
      EXPECT_TRUE(inside ? e == 0 : e == Mscu::kIllegalAddress) << a << " " << n;
    } else {
      const int e = m.write(a, buf.data(), std::min(n, 200));
      const bool whole = (a == Mscu::kSetPosition && n == 56) || (a == Mscu::kGetStatus && n == 8);
      EXPECT_TRUE(whole ? e == 0 : (e == Mscu::kIllegalAddress || e == Mscu::kIllegalValue)) << a << " " << n;
    }
  }
  // Whatever the random commands did, every set point stayed within the strokes (the loop's own check).
  const nlohmann::json status = t.s->status();  // kept: a range-for over a temporary's member dangles
  for (const auto& a : status["axes"]) EXPECT_NE(a["drive_status"], "fault");
}

TEST(Rotctld, RepliesAsRotctldDoes) {
  TempService t("rpa");
  RotctldSession r(*t.s, "gtest");
  bool close = false;
  EXPECT_EQ(r.handle("\\dump_state", close),
            "1\n2\nmin_az=0.000000\nmax_az=360.000000\nmin_el=10.000000\nmax_el=90.000000\nsouth_zero=0\n"
            "rot_type=AzEl\ndone\n");
  EXPECT_EQ(r.handle("p", close), "0.00\n90.00\n");  // the stow at the zenith, from the actual lengths
  EXPECT_EQ(r.handle("+p\r", close), "get_pos:\nAzimuth: 0.00\nElevation: 90.00\nRPRT 0\n");
  EXPECT_EQ(r.handle(";p", close), "get_pos:;Azimuth: 0.00;Elevation: 90.00;RPRT 0\n");
  EXPECT_EQ(r.handle("P 200 40", close), "RPRT -9\n");  // not enabled: refused by the state
  EXPECT_EQ(t.command({{"command", "enable"}})["answer"], "accepted");
  ASSERT_TRUE(t.wait([](const nlohmann::json& s) { return s["summary_state"] == "ENABLED"; }));
  EXPECT_EQ(r.handle("P 135 15", close), "RPRT -1\n");                  // a length outside its stroke
  EXPECT_EQ(r.handle("+P 100 5", close), "set_pos: 100 5\nRPRT -1\n");  // below the elevation limit
  EXPECT_EQ(r.handle("P 200,5 40", close), "RPRT 0\n");  // Hamlib takes ',' for the decimal point
  ASSERT_TRUE(t.wait([](const nlohmann::json& s) {
    return !s["moving"].get<bool>() && std::abs(s["pose"]["azimuth_deg"].get<double>() - 200.5) < 0.004;
  }));
  const std::string p = r.handle("p", close);
  EXPECT_EQ(p, "200.50\n40.00\n");
  EXPECT_EQ(r.handle("", close), "");
  EXPECT_EQ(r.handle("# a comment", close), "");
  EXPECT_EQ(r.handle("S K", close), "RPRT 0\nRPRT 0\n");  // two commands on a line, as rotctld reads words
  EXPECT_FALSE(close);
  EXPECT_EQ(r.handle("q", close), "");
  EXPECT_TRUE(close);
}

TEST(Rotctld, RandomLinesNeverThrowAndEveryReplyIsFramed) {
  TempService t("rpa");
  RotctldSession r(*t.s, "gtest");
  std::mt19937 rng(5);
  const std::string alphabet = "PpSKM_s\\+;|,qQ#0123456789.-e nNaAiI\t\r_abcdefghijklmnopqrstuvwxyz";
  std::uniform_int_distribution<int> len(0, 300), ch(0, static_cast<int>(alphabet.size()) - 1), byte(0, 255),
      binary(0, 9);
  for (int k = 0; k < 5000; ++k) {
    std::string line;
    const int n = len(rng);
    for (int i = 0; i < n; ++i)
      line += binary(rng) == 0 ? static_cast<char>(byte(rng)) : alphabet[static_cast<std::size_t>(ch(rng))];
    line.erase(std::remove(line.begin(), line.end(), '\n'), line.end());
    bool close = false;
    std::string reply;
    ASSERT_NO_THROW(reply = r.handle(line, close)) << line;
    if (!reply.empty()) {
      EXPECT_EQ(reply.back(), '\n') << line;
    }
    if (line.size() > RotctldSession::kMaxLine + 1) {
      EXPECT_EQ(reply, "RPRT -1\n");
    }
    EXPECT_LE(reply.size(), 4096u);
  }
}
