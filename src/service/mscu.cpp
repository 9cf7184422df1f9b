#include "dishmotion/service/mscu.hpp"

#include <cmath>
#include <cstring>

#include <fmt/format.h>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"
#include "dishmotion/service/service.hpp"

namespace dishmotion::service {


namespace {

// 1601-01-01 to 1970-01-01: 134 774 days of 86 400 s.
constexpr double kEpochOffset = 11644473600.0;

constexpr const char* kAxisNames[7] = {"AX", "AY", "AZ1", "AZ2", "AZ3", "YP", "ZP"};
constexpr double kMoving = 1e-6;  // [m/s]: an axis faster than 1 µm/s is moving (the frame's state)

// Little-endian fields at byte offsets of DISCOS's structs (x86-64, natural alignment).
template <std::size_t N>
void put(std::array<std::uint8_t, N>& b, std::size_t at, std::uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i)
    b[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> (8 * i));
}
template <std::size_t N>
void put_f64(std::array<std::uint8_t, N>& b, std::size_t at, double x) {
  std::uint64_t v = 0;
  std::memcpy(&v, &x, sizeof v);
  put(b, at, v, 8);
}
template <std::size_t N>
std::uint64_t get(const std::array<std::uint8_t, N>& b, std::size_t at, int bytes) {
  std::uint64_t v = 0;
  for (int i = 0; i < bytes; ++i)
    v |= static_cast<std::uint64_t>(b[at + static_cast<std::size_t>(i)]) << (8 * i);
  return v;
}
template <std::size_t N>
double get_f64(const std::array<std::uint8_t, N>& b, std::size_t at) {
  const std::uint64_t v = get(b, at, 8);
  double x = 0;
  std::memcpy(&x, &v, sizeof x);
  return x;
}

}  // namespace

// In integers where a double would lose the ticks (1.3e17 of them today: 16 ticks a double's step).
constexpr std::int64_t kEpochTicks = static_cast<std::int64_t>(kEpochOffset) * 10000000;
double mscu_ticks_to_unix(std::uint64_t ticks) {
  // Unsigned on both sides: any 64-bit value a client writes is a time (before 1970 negative), never an
  // overflow.
  constexpr auto e = static_cast<std::uint64_t>(kEpochTicks);
  return ticks >= e ? static_cast<double>(ticks - e) * 1e-7 : -static_cast<double>(e - ticks) * 1e-7;
}
std::uint64_t unix_to_mscu_ticks(double unix_seconds) {
  // 1601 … 30 000 years on (the service's own clock: always well inside); outside, the nearest end.
  if (!(unix_seconds > -kEpochOffset)) return 0;
  if (unix_seconds > 9e11) return unix_to_mscu_ticks(9e11);
  const double whole = std::floor(unix_seconds);
  return static_cast<std::uint64_t>(kEpochTicks + static_cast<std::int64_t>(whole) * 10000000 +
                                    std::llround((unix_seconds - whole) * 1e7));
}

Mscu::Mscu(Service& service, std::string who) : s_(service), who_(std::move(who)) {
  const operations::Positioner& p = s_.positioner();
  if (p.xy_mount() != nullptr || p.axes().size() != 7)
    throw InputError(
        fmt::format("the Medicina MSCU needs the Medicina positioner (AX, AY, AZ1, AZ2, AZ3, YP, "
                    "ZP); '{}' is not",
                    p.description().name));
  for (int k = 0; k < 7; ++k) {
    bool found = false;
    for (std::size_t i = 0; i < p.axes().size(); ++i)
      if (p.axes()[i].name == kAxisNames[k]) {
        axis_[static_cast<std::size_t>(k)] = static_cast<int>(i);
        found = true;
      }
    if (!found)
      throw InputError(fmt::format("the Medicina MSCU needs an axis {}; '{}' has none", kAxisNames[k],
                                   p.description().name));
  }
  // Already enabled (through the API): the unit is operational; otherwise blocked until DISCOS's reset.
  phase_ = s_.snapshot().summary == SummaryState::kEnabled ? Phase::kOperational : Phase::kBlocked;
  refresh();
}

int Mscu::submit(const Command& cmd) {
  const Submitted s = s_.submit(cmd, "modbus", who_);
  if (s.answer.accepted) return 0;
  return static_cast<int>(s.answer.by_state() ? kErrorState : kErrorValue);
}

int Mscu::submit(CommandKind kind) { return submit(Command::of(kind)); }

int Mscu::read(int address, int count, std::uint16_t* out) {
  if (count < 1 || address < kFirst || address + count > kEnd) return kIllegalAddress;
  refresh();
  std::memcpy(out, reg_.data() + (address - kFirst), static_cast<std::size_t>(count) * sizeof(std::uint16_t));
  return 0;
}

int Mscu::write(int address, const std::uint16_t* values, int count) {
  if (address == kSetPosition && count == kSetPositionCount) {
    std::array<std::uint8_t, 112> b{};
    for (int k = 0; k < count; ++k) {
      b[static_cast<std::size_t>(2 * k)] = static_cast<std::uint8_t>(values[k] & 0xff);
      b[static_cast<std::size_t>(2 * k + 1)] = static_cast<std::uint8_t>(values[k] >> 8);
    }
    std::memcpy(reg_.data() + (address - kFirst), values, static_cast<std::size_t>(count) * 2);
    set_position(b);
    return 0;
  }
  if (address == kGetStatus && count == kGetStatusCount) {
    std::memcpy(reg_.data() + (address - kFirst), values, static_cast<std::size_t>(count) * 2);
    // Its ID is echoed in the status (DISCOS reads the status without it; a client may use it).
    status_id_ = 0;
    for (int k = 0; k < 4; ++k) status_id_ |= static_cast<std::uint64_t>(values[4 + k]) << (16 * k);
    return 0;
  }
  // Only whole command blocks are written; the answer and the status are the unit's.
  const bool inside = address >= kFirst && address + count <= kEnd && count >= 1;
  return inside && (address == kSetPosition || address == kGetStatus) ? kIllegalValue : kIllegalAddress;
}

void Mscu::set_position(const std::array<std::uint8_t, 112>& b) {
  const std::uint64_t id = get(b, 8, 8);
  const auto mode = static_cast<std::uint32_t>(get(b, 16, 4));
  const double time = mscu_ticks_to_unix(get(b, 0, 8));
  const std::uint8_t enable = b[65], ack = b[66];
  std::uint32_t error = 0;
  const Status st = s_.snapshot();
  // DISCOS's reset: enable 0, then 1, then a rising edge of acknowledge.
  if (enable == 0) {
    phase_ = Phase::kBlocked;
    if (st.summary == SummaryState::kEnabled) error = static_cast<std::uint32_t>(submit(CommandKind::kDisable));
  } else if (phase_ == Phase::kBlocked) {
    phase_ = Phase::kInterlock;
  } else if (phase_ == Phase::kInterlock && ack == 1 && last_ack_ == 0) {
    if (st.summary == SummaryState::kFault) error = static_cast<std::uint32_t>(submit(CommandKind::kReset));
    if (error == 0 && st.summary != SummaryState::kEnabled)
      error = static_cast<std::uint32_t>(submit(CommandKind::kEnable));
    if (error == 0) phase_ = Phase::kOperational;
  } else if (phase_ == Phase::kOperational) {
    // The positions of the focus `mode` names (mm in the frame, SI here).
    std::vector<std::pair<int, double>> target;
    if (mode > 1) {
      error = kErrorValue;
    } else {
      const int first = mode == 0 ? 5 : 0, n = mode == 0 ? 2 : 5;
      for (int k = 0; k < n; ++k) {
        const double x = get_f64(b, 24 + 8 * static_cast<std::size_t>(k));
        if (!std::isfinite(x)) error = kErrorValue;
        target.emplace_back(axis_[static_cast<std::size_t>(first + k)], units::mm_to_m(x));
      }
    }
    if (error == 0) {
      const bool transfer =
          st.motion == MotionState::kTransferToPrimary || st.motion == MotionState::kTransferToSecondary;
      operations::AxisPositions actual;
      for (int i = 0; i < st.axes; ++i) actual.push_back(st.axis[static_cast<std::size_t>(i)].actual);
      const bool primary = s_.positioner().at_primary(actual);
      if (transfer) {
        error = kErrorState;  // a focus change under way: its end is the next command's start
      } else if ((mode == 0) != primary) {
        // The other focus: the focus change in its safe order, ending on this command's positions.
        cmd::FocusChange c;
        c.to = mode == 0 ? operations::Focus::kPrimary : operations::Focus::kSecondary;
        c.positions = target;
        error = static_cast<std::uint32_t>(submit(c));
      } else if (time > s_.now() + 0.05) {
        // Time-tagged: a program-track point at that time (appended to the running track, or starting one).
        TrackPoint q;
        q.time = time;
        for (const auto& [i, x] : target) {
          q.mask |= 1U << i;
          q.position[static_cast<std::size_t>(i)] = x;
        }
        error = static_cast<std::uint32_t>(submit(cmd::ProgramTrack{{q}}));
      } else {
        cmd::Move c;
        c.targets = target;
        error = static_cast<std::uint32_t>(submit(c));
      }
    }
  } else {
    error = kErrorState;  // positions while the unit is not reset
  }
  last_ack_ = ack;
  // The answer: this command's ID, processed.
  std::array<std::uint8_t, 24> a{};
  put(a, 0, unix_to_mscu_ticks(s_.now()), 8);
  put(a, 8, id, 8);
  put(a, 16, 1, 4);
  put(a, 20, error, 4);
  for (int k = 0; k < kAnswerCount; ++k)
    reg_[static_cast<std::size_t>(kAnswer - kFirst + k)] = static_cast<std::uint16_t>(
        a[static_cast<std::size_t>(2 * k)] | (a[static_cast<std::size_t>(2 * k + 1)] << 8));
}

void Mscu::refresh() {
  const Status st = s_.snapshot();
  const SummaryState summary = st.summary;
  operations::AxisPositions actual;
  for (int i = 0; i < st.axes; ++i) actual.push_back(st.axis[static_cast<std::size_t>(i)].actual);
  const bool primary = s_.positioner().at_primary(actual);
  const bool to_primary = st.motion == MotionState::kTransferToPrimary,
             to_secondary = st.motion == MotionState::kTransferToSecondary;
  using namespace mscu_status;
  std::uint8_t code = kSystemBlock;
  if (phase_ == Phase::kInterlock)
    code = kInterlock;
  else if (phase_ == Phase::kOperational) {
    if (summary == SummaryState::kFault)
      code = kInterlock;  // a fault: DISCOS's reset clears it
    else if (summary != SummaryState::kEnabled)
      code = kSystemBlock;
    else if (to_primary)
      code = kTransferToPrimary;
    else if (to_secondary)
      code = kTransferToSecondary;
    else
      code = primary ? kPrimary : kSecondary;
  }
  // The positions of the focus the code names (DISCOS's positionFromAxes reads them so).
  const bool show_primary = code == kTransferToPrimary || (code != kTransferToSecondary && primary);
  std::array<std::uint8_t, 120> b{};
  put(b, 0, unix_to_mscu_ticks(s_.now()), 8);
  put(b, 8, status_id_, 8);
  b[16] = code;
  b[17] = st.warnings == 0 ? 0 : 1;
  // pfr_status, sr_status (ASSUMPTION: DISCOS does not read them): 0 at rest, 1 moving, 2 a fault.
  auto part = [&](int from, int to) {
    std::uint8_t v = 0;
    for (int k = from; k < to; ++k) {
      const AxisStatus& a = st.axis[static_cast<std::size_t>(axis_[static_cast<std::size_t>(k)])];
      if (a.drive == DriveStatus::kFault) return std::uint8_t{2};
      if (std::abs(a.speed) > kMoving) v = 1;
    }
    return v;
  };
  b[18] = part(5, 7);
  b[19] = part(0, 5);
  // status (ASSUMPTION, DISCOS does not read it): bit 0 enabled, bit 1 moving, bit 2 a fault.
  put(b, 20,
      (summary == SummaryState::kEnabled ? 1U : 0U) | (st.moving ? 2U : 0U) |
          (summary == SummaryState::kFault ? 4U : 0U),
      4);
  put(b, 24, show_primary ? 0 : 1, 4);
  // conf, escs, enable, acknowledge, speed_enable: as last commanded.
  const auto cmd_byte = [&](int offset) {
    const std::uint16_t r = reg_[static_cast<std::size_t>(offset / 2)];
    return static_cast<std::uint8_t>(offset % 2 ? r >> 8 : r & 0xff);
  };
  put(b, 28, static_cast<std::uint64_t>(reg_[10]) | (static_cast<std::uint64_t>(reg_[11]) << 16), 4);
  for (int k = 0; k < 4; ++k) b[static_cast<std::size_t>(32 + k)] = cmd_byte(64 + k);
  // Per axis: x_yp, y_zp, z1, z2, z3 — the primary's YP, ZP (and nothing) or the secondary's five.
  for (int k = 0; k < 5; ++k) {
    const int which = show_primary ? (k < 2 ? 5 + k : -1) : k;
    const std::size_t at = 40 + 16 * static_cast<std::size_t>(k);
    if (which < 0) continue;
    const AxisStatus& a = st.axis[static_cast<std::size_t>(axis_[static_cast<std::size_t>(which)])];
    put(b, at, a.drive == DriveStatus::kEnabled ? 1 : 0, 4);
    // state (ASSUMPTION): 0 at rest, 1 moving, 2 a fault.
    put(b, at + 4, a.drive == DriveStatus::kFault ? 2 : std::abs(a.speed) > kMoving ? 1 : 0, 4);
    put_f64(b, at + 8, units::m_to_mm(a.actual));
  }
  for (int k = 0; k < kStatusCount; ++k)
    reg_[static_cast<std::size_t>(kStatus - kFirst + k)] = static_cast<std::uint16_t>(
        b[static_cast<std::size_t>(2 * k)] | (b[static_cast<std::size_t>(2 * k + 1)] << 8));
}

}  // namespace dishmotion::service
