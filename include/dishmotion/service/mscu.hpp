#pragma once
/// @file
/// The Medicina minor-servo control unit (MSCU) as DISCOS's MedicinaMinorServo component drives it over
/// Modbus TCP (spec service.md §6; DISCOS Medicina/Servers/MedicinaMinorServo: MedMinorServoProtocol.hpp,
/// MedMinorServoModbus.cpp, MedMinorServoControl.cpp, MedMinorServoGeometry.cpp), played by the Service:
/// the register map and what a write of each block does. Without sockets: the daemon's libmodbus server
/// calls read() and write() with the registers of each request.
///
/// Registers (holding, function 3 to read, 16 to write): 512 set-position command (56 registers, written
/// whole), 576 its answer (12), 640 get-status command (8, written whole), 704 status (60); DISCOS's byte
/// addresses 1024/1152/1280/1408 halved. Each block is the raw memory of DISCOS's struct, x86-64 layout with
/// natural alignment, little-endian: register k holds bytes 2k (low) and 2k+1 (high). Positions in mm (the
/// actuators' readings: DISCOS does the kinematics), times in 100 ns ticks since 1601-01-01 UTC.
///
/// What a set-position command does (the control unit's part, which DISCOS's sources imply):
/// - the ID: the answer's ID becomes the command's once it has been processed (DISCOS writes ID + 1 and polls
///   the answer for it); `returned` 1, `error` 0 when accepted, else kErrorValue (a position outside a
///   stroke, NaN, a bad mode: nothing moves, never clamped; the service records an event) or kErrorState
///   (refused by the state: not reset, a fault, a transfer under way);
/// - enable, acknowledge (DISCOS's reset): enable 0 → SYSTEM_BLOCK (the drives disabled); enable 1 →
///   INTERLOCK; a rising edge of acknowledge → the faults reset, the drives enabled, a success code
///   (PRIMARY or SECONDARY);
/// - once enabled, the positions of the focus `mode` names (0 primary: pos_x_yp = YP, pos_y_zp = ZP; 1
///   secondary: AX, AY, AZ1, AZ2, AZ3): in the other focus, a focus change to them in its safe order
///   (TRANSFER_TO_PRIMARY or TRANSFER_TO_SECONDARY while it runs); in this focus, at once when `time` is not
///   in the future, else a program-track point at that time (a stream of them is followed as a track).
///   speed_enable and the speeds are shown back but not applied (ASSUMPTION: the service moves at the axes'
///   limits; DISCOS sets them only in set_position_with_speed/_with_time, which its scans use).
#include <array>
#include <cstdint>
#include <string>

#include "dishmotion/service/commands.hpp"

namespace dishmotion::service {

class Service;

/// DISCOS's system_status codes (MedMinorServoProtocol.hpp).
namespace mscu_status {
inline constexpr std::uint8_t kLocal = 1, kInterlock = 2, kSystemBlock = 5, kSrBlock = 6, kPfrBlock = 7,
                              kPrimaryDisabled = 8, kSecondaryDisabled = 9, kPrimary = 10, kSecondary = 11,
                              kTransferToPrimary = 12, kTransferToSecondary = 13;
}

/// 100 ns ticks since 1601-01-01 00:00 UTC ↔ seconds since 1970 (both without leap seconds, as POSIX time
/// and DISCOS's ACS time minus 6653 days: MedMinorServoTime.cpp).
double mscu_ticks_to_unix(std::uint64_t ticks);
std::uint64_t unix_to_mscu_ticks(double unix_seconds);

class Mscu {
 public:
  static constexpr int kSetPosition = 512, kSetPositionCount = 56;  // 112 bytes
  static constexpr int kAnswer = 576, kAnswerCount = 12;            // 24 bytes
  static constexpr int kGetStatus = 640, kGetStatusCount = 8;       // 16 bytes
  static constexpr int kStatus = 704, kStatusCount = 60;            // 120 bytes
  static constexpr int kFirst = 512, kEnd = 768;                    // the registers served: [512, 768)
  static constexpr std::uint32_t kErrorValue = 1, kErrorState = 2;

  /// Modbus exception codes (the protocol's own): 2 illegal data address, 3 illegal data value.
  static constexpr int kIllegalAddress = 2, kIllegalValue = 3;

  /// Throws InputError when the positioner is not Medicina's (the axes AX, AY, AZ1, AZ2, AZ3, YP, ZP).
  Mscu(Service& service, std::string who);

  /// A read of `count` registers from `address` (function 3): the status and answer brought up to date, the
  /// registers copied to `out`. Returns 0, or the Modbus exception code (outside [512, 768)).
  int read(int address, int count, std::uint16_t* out);
  /// A write (function 16): 0, or the exception code (anything but a whole set-position or get-status block).
  int write(int address, const std::uint16_t* values, int count);

 private:
  enum class Phase { kBlocked, kInterlock, kOperational };
  void set_position(const std::array<std::uint8_t, 112>& b);
  void refresh();
  int submit(const Command& cmd);  // 0 accepted, else kErrorValue / kErrorState
  int submit(CommandKind kind);
  Service& s_;
  std::string who_;
  std::array<int, 7> axis_{};  // service axis index of AX, AY, AZ1, AZ2, AZ3, YP, ZP
  std::array<std::uint16_t, kEnd - kFirst> reg_{};
  Phase phase_ = Phase::kBlocked;
  std::uint8_t last_ack_ = 0;
  std::uint64_t status_id_ = 0;
};

}  // namespace dishmotion::service
