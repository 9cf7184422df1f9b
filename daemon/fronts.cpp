#include "fronts.hpp"

#include <boost/asio/write.hpp>

#include <fmt/format.h>
#include <modbus/modbus.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <memory>
#include <thread>

#include "dishmotion/core/error.hpp"
#include "dishmotion/service/mscu.hpp"
#include "dishmotion/service/rotctld.hpp"

namespace dishmotiond {

using tcp = boost::asio::ip::tcp;
namespace ds = dishmotion::service;

namespace {

constexpr int kMaxClients = 16;          // per front
constexpr int kSendTimeoutS = 5;         // a client that stops reading is dropped after this
constexpr int kMaxLinesPerSecond = 500;  // a rotctld client's commands

void set_send_timeout(int fd) {
  timeval tv{kSendTimeoutS, 0};
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
}

std::string endpoint_text(const tcp::endpoint& e) {
  return fmt::format("{}:{}", e.address().to_string(), e.port());
}

// The io_context the listeners' sockets belong to (synchronous use only: no run()).
boost::asio::io_context& io() {
  static boost::asio::io_context ctx;
  return ctx;
}

}  // namespace

AllowList::AllowList(const std::vector<std::string>& addresses) {
  for (const std::string& a : addresses) {
    boost::system::error_code ec;
    const auto addr = boost::asio::ip::make_address(a, ec);
    if (ec)
      throw dishmotion::InputError(
          fmt::format("allowed client '{}' is not an IP address ({})", a, ec.message()));
    list_.push_back(addr);
  }
}

bool AllowList::allows(const boost::asio::ip::address& a) const {
  if (list_.empty()) return a.is_loopback();
  for (const auto& x : list_)
    if (x == a) return true;
  return false;
}

std::string AllowList::describe() const {
  if (list_.empty()) return "loopback clients";
  std::string s;
  for (const auto& x : list_) s += (s.empty() ? "" : ", ") + x.to_string();
  return s;
}

tcp::endpoint parse_endpoint(const std::string& text, const std::string& what, bool allow_remote) {
  const auto colon = text.rfind(':');
  if (colon == std::string::npos)
    throw dishmotion::InputError(fmt::format("{} {}: must be ADDRESS:PORT", what, text));
  boost::system::error_code ec;
  const auto address = boost::asio::ip::make_address(text.substr(0, colon), ec);
  if (ec)
    throw dishmotion::InputError(
        fmt::format("{} {}: '{}' is not an IP address", what, text, text.substr(0, colon)));
  int port = -1;
  try {
    std::size_t used = 0;
    port = std::stoi(text.substr(colon + 1), &used);
    if (used != text.size() - colon - 1) port = -1;
  } catch (const std::exception&) {
    port = -1;
  }
  if (port < 0 || port > 65535)
    throw dishmotion::InputError(fmt::format("{} {}: the port must be in [0, 65535]", what, text));
  if (!address.is_loopback() && !allow_remote)
    throw dishmotion::InputError(
        fmt::format("{} {}: not a loopback address; add --allow-remote to mean it", what, text));
  return {address, static_cast<unsigned short>(port)};
}

// ---- rotctld: a thread per client, a line at a time, each reply in one write ------------------------------

tcp::endpoint start_rotctld(ds::Service& service, const tcp::endpoint& at, const AllowList& allow) {
  // Checked here, before the socket is opened: the session refuses a positioner that is not an XY mount.
  { ds::RotctldSession probe(service, "check"); }
  auto acceptor = std::make_shared<tcp::acceptor>(io(), at);
  const tcp::endpoint bound = acceptor->local_endpoint();
  auto clients = std::make_shared<std::atomic<int>>(0);
  std::thread([&service, acceptor, clients, allow] {
    for (;;) {
      boost::system::error_code ec;
      tcp::socket socket(io());
      acceptor->accept(socket, ec);
      if (ec) {
        if (ec == boost::asio::error::bad_descriptor) return;
        continue;
      }
      const tcp::endpoint peer = socket.remote_endpoint(ec);
      if (ec || !allow.allows(peer.address()) || clients->load() >= kMaxClients) {
        if (!ec && !allow.allows(peer.address()))
          fmt::print(stderr, "dishmotiond: rotctld: {} is not an allowed client ({}); closed\n",
                     endpoint_text(peer), allow.describe());
        socket.close(ec);
        continue;
      }
      clients->fetch_add(1);
      std::thread([&service, clients, peer, s = std::move(socket)]() mutable {
        try {
          set_send_timeout(s.native_handle());
          ds::RotctldSession session(service, endpoint_text(peer));
          std::string buffer;
          bool discarding = false;  // inside a line longer than the limit: dropped up to its end
          std::array<char, 1024> chunk{};
          boost::system::error_code err;
          auto second_start = std::chrono::steady_clock::now();
          int lines_this_second = 0;
          for (bool open = true; open;) {
            const std::size_t n = s.read_some(boost::asio::buffer(chunk), err);
            if (err) break;
            buffer.append(chunk.data(), n);
            if (discarding && buffer.find('\n') == std::string::npos) {
              buffer.clear();  // still inside the overlong line
              continue;
            }
            std::size_t nl;
            while (open && (nl = buffer.find('\n')) != std::string::npos) {
              const std::string line = buffer.substr(0, nl);
              buffer.erase(0, nl + 1);
              if (discarding) {
                discarding = false;
                continue;
              }
              // At most kMaxLinesPerSecond a client (gpredict polls about once a second): more waits, and TCP
              // makes the client wait too; a flood cannot take the CPU from the loop.
              if (++lines_this_second > kMaxLinesPerSecond) {
                std::this_thread::sleep_until(second_start + std::chrono::seconds(1));
                lines_this_second = 1;
              }
              if (std::chrono::steady_clock::now() - second_start >= std::chrono::seconds(1)) {
                second_start = std::chrono::steady_clock::now();
                lines_this_second = 1;
              }
              bool close = false;
              const std::string reply = session.handle(line, close);
              if (!reply.empty()) boost::asio::write(s, boost::asio::buffer(reply), err);
              if (err || close) open = false;
            }
            if (open && buffer.size() > ds::RotctldSession::kMaxLine) {
              // A line with no end in sight: refused once, the rest of it dropped.
              const std::string reply = "RPRT -1\n";
              boost::asio::write(s, boost::asio::buffer(reply), err);
              buffer.clear();
              discarding = true;
              if (err) break;
            }
          }
          s.shutdown(tcp::socket::shutdown_both, err);
        } catch (const std::exception& e) {
          fmt::print(stderr, "dishmotiond: rotctld {}: {}\n", endpoint_text(peer), e.what());
        }
        clients->fetch_sub(1);
      }).detach();
    }
  }).detach();
  return bound;
}

// ---- Modbus TCP (libmodbus): one thread, select() over the clients, the MSCU's registers
// -------------------

tcp::endpoint start_modbus(ds::Service& service, const tcp::endpoint& at, const AllowList& allow) {
  auto mscu =
      std::make_shared<ds::Mscu>(service, "modbus");  // throws for a positioner that is not Medicina's
  // libmodbus's own listener takes a port and an address string; a bound port 0 is read back from the socket.
  const std::string host = at.address().to_string();
  modbus_t* ctx = modbus_new_tcp(host.c_str(), at.port());
  if (ctx == nullptr)
    throw dishmotion::InputError(fmt::format("modbus {}: {}", endpoint_text(at), modbus_strerror(errno)));
  const int server = modbus_tcp_listen(ctx, kMaxClients);
  if (server < 0) {
    const std::string why = modbus_strerror(errno);
    modbus_free(ctx);
    throw dishmotion::InputError(fmt::format("modbus {}: cannot listen: {}", endpoint_text(at), why));
  }
  sockaddr_storage ss{};
  socklen_t len = sizeof ss;
  getsockname(server, reinterpret_cast<sockaddr*>(&ss), &len);
  unsigned short port = at.port();
  if (ss.ss_family == AF_INET) port = ntohs(reinterpret_cast<sockaddr_in*>(&ss)->sin_port);
  if (ss.ss_family == AF_INET6) port = ntohs(reinterpret_cast<sockaddr_in6*>(&ss)->sin6_port);
  // The registers libmodbus answers from: [512, 768), refreshed by the MSCU before each read.
  modbus_mapping_t* map =
      modbus_mapping_new_start_address(0, 0, 0, 0, ds::Mscu::kFirst, ds::Mscu::kEnd - ds::Mscu::kFirst, 0, 0);
  std::thread([ctx, server, map, mscu, allow] {
    fd_set all;
    FD_ZERO(&all);
    FD_SET(server, &all);
    int top = server;
    std::array<std::uint8_t, MODBUS_TCP_MAX_ADU_LENGTH> query{};
    const int header = modbus_get_header_length(ctx);
    for (;;) {
      fd_set ready = all;
      if (select(top + 1, &ready, nullptr, nullptr, nullptr) < 0) {
        if (errno == EINTR) continue;
        return;
      }
      for (int fd = 0; fd <= top; ++fd) {
        if (!FD_ISSET(fd, &ready)) continue;
        if (fd == server) {
          sockaddr_storage peer{};
          socklen_t plen = sizeof peer;
          const int c = accept(server, reinterpret_cast<sockaddr*>(&peer), &plen);
          if (c < 0) continue;
          char who[64] = "?";
          boost::asio::ip::address a;
          if (peer.ss_family == AF_INET) {
            a = boost::asio::ip::address_v4(ntohl(reinterpret_cast<sockaddr_in*>(&peer)->sin_addr.s_addr));
          } else if (peer.ss_family == AF_INET6) {
            boost::asio::ip::address_v6::bytes_type b;
            std::memcpy(b.data(), &reinterpret_cast<sockaddr_in6*>(&peer)->sin6_addr, 16);
            a = boost::asio::ip::address_v6(b);
          }
          fmt::format_to_n(who, sizeof who - 1, "{}", a.to_string()).out[0] = 0;
          int open = 0;
          for (int k = 0; k <= top; ++k) open += (k != server && FD_ISSET(k, &all)) ? 1 : 0;
          if (!allow.allows(a) || open >= kMaxClients || c >= FD_SETSIZE) {
            if (!allow.allows(a))
              fmt::print(stderr, "dishmotiond: modbus: {} is not an allowed client ({}); closed\n", who,
                         allow.describe());
            close(c);
            continue;
          }
          set_send_timeout(c);
          // A request must arrive whole once it has begun: 0.5 s between its bytes at most (libmodbus's byte
          // timeout, below), so that a partial frame holds the other clients no longer than that.
          FD_SET(c, &all);
          top = std::max(top, c);
          continue;
        }
        modbus_set_socket(ctx, fd);
        modbus_set_byte_timeout(ctx, 0, 500000);
        const int rc = modbus_receive(ctx, query.data());
        if (rc < 0) {
          // The client closed, or sent what is not a Modbus TCP frame, or stopped within one (libmodbus
          // cannot resynchronise): the connection is closed.
          close(fd);
          FD_CLR(fd, &all);
          continue;
        }
        if (rc == 0) continue;  // not for this unit
        const int function = query[static_cast<std::size_t>(header)];
        const int address =
            (query[static_cast<std::size_t>(header + 1)] << 8) | query[static_cast<std::size_t>(header + 2)];
        const int count =
            (query[static_cast<std::size_t>(header + 3)] << 8) | query[static_cast<std::size_t>(header + 4)];
        int exception = 0;
        if (function == MODBUS_FC_READ_HOLDING_REGISTERS) {
          if (count < 1 || count > MODBUS_MAX_READ_REGISTERS)
            exception = MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
          else {
            std::array<std::uint16_t, MODBUS_MAX_READ_REGISTERS> v{};
            exception = mscu->read(address, count, v.data());
            if (exception == 0)
              std::copy_n(v.data(), count, map->tab_registers + (address - ds::Mscu::kFirst));
          }
        } else if (function == MODBUS_FC_WRITE_MULTIPLE_REGISTERS) {
          const int bytes = query[static_cast<std::size_t>(header + 5)];
          if (count < 1 || count > MODBUS_MAX_WRITE_REGISTERS || bytes != 2 * count ||
              rc < header + 6 + bytes)
            exception = MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
          else {
            std::array<std::uint16_t, MODBUS_MAX_WRITE_REGISTERS> v{};
            for (int k = 0; k < count; ++k)
              v[static_cast<std::size_t>(k)] =
                  static_cast<std::uint16_t>((query[static_cast<std::size_t>(header + 6 + 2 * k)] << 8) |
                                             query[static_cast<std::size_t>(header + 7 + 2 * k)]);
            exception = mscu->write(address, v.data(), count);
          }
        } else {
          exception = MODBUS_EXCEPTION_ILLEGAL_FUNCTION;
        }
        // libmodbus answers from the mapping (a read: the registers just refreshed; a write: echoed).
        const int sent = exception != 0
                             ? modbus_reply_exception(ctx, query.data(), static_cast<unsigned>(exception))
                             : modbus_reply(ctx, query.data(), rc, map);
        if (sent < 0) {
          close(fd);
          FD_CLR(fd, &all);
        }
      }
    }
  }).detach();
  return {at.address(), port};
}

}  // namespace dishmotiond
