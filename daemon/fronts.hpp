#pragma once
// The listeners of the protocols existing clients speak (docs/protocols.md): rotctld (Hamlib) and the
// Medicina MSCU over Modbus TCP. Sockets only: what each line or frame means is the service library's
// (dishmotion/service/rotctld.hpp, mscu.hpp). Off unless enabled; an allow-list of client addresses (spec
// service.md §7); bounded clients, line and frame sizes; a client that stops reading is dropped after 5 s.
#include <boost/asio/ip/tcp.hpp>

#include <string>
#include <vector>

#include "dishmotion/service/service.hpp"

namespace dishmotiond {

/// Client addresses allowed to connect to a protocol front (exact addresses; default: the loopback ones).
class AllowList {
 public:
  AllowList() = default;
  /// Throws dishmotion::InputError naming the address that does not parse.
  explicit AllowList(const std::vector<std::string>& addresses);
  bool allows(const boost::asio::ip::address& a) const;
  std::string describe() const;

 private:
  std::vector<boost::asio::ip::address> list_;
};

/// "ADDRESS:PORT" → endpoint; a non-loopback address needs `allow_remote`. Throws InputError naming `what`.
boost::asio::ip::tcp::endpoint parse_endpoint(const std::string& text, const std::string& what,
                                              bool allow_remote);

/// Starts the rotctld listener on its own thread (a thread per client, at most 16). Returns the bound
/// endpoint (port 0: the one chosen). Throws InputError when the positioner is not an XY mount.
boost::asio::ip::tcp::endpoint start_rotctld(dishmotion::service::Service& service,
                                             const boost::asio::ip::tcp::endpoint& at,
                                             const AllowList& allow);

/// Starts the Modbus TCP server (libmodbus) playing the Medicina MSCU on its own thread. Returns the bound
/// endpoint. Throws InputError when the positioner is not a subreflector with primary-focus receivers.
boost::asio::ip::tcp::endpoint start_modbus(dishmotion::service::Service& service,
                                            const boost::asio::ip::tcp::endpoint& at, const AllowList& allow);

}  // namespace dishmotiond
