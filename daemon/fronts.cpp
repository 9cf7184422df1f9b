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

namespace {

// The peer's address of accepted socket `c`'s `peer`.
boost::asio::ip::address peer_address(const sockaddr_storage& peer) {
  if (peer.ss_family == AF_INET)
    return boost::asio::ip::address_v4(ntohl(reinterpret_cast<const sockaddr_in*>(&peer)->sin_addr.s_addr));
  if (peer.ss_family == AF_INET6) {
    boost::asio::ip::address_v6::bytes_type b;
    std::memcpy(b.data(), &reinterpret_cast<const sockaddr_in6*>(&peer)->sin6_addr, 16);
    return boost::asio::ip::address_v6(b);
  }
  return {};
}

// One Modbus request of `rc` bytes in `query` (its header `header` bytes) answered from the MSCU: the
// exception code, 0 when the registers in `map` are the answer.
int modbus_answer(ds::Mscu& mscu, const std::uint8_t* query, int rc, int header, modbus_mapping_t* map) {
  const auto at = [&](int k) { return static_cast<int>(query[static_cast<std::size_t>(header + k)]); };
  const int function = at(0);
  const int address = (at(1) << 8) | at(2);
  const int count = (at(3) << 8) | at(4);
  if (function == MODBUS_FC_READ_HOLDING_REGISTERS) {
    if (count < 1 || count > MODBUS_MAX_READ_REGISTERS) return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
    std::array<std::uint16_t, MODBUS_MAX_READ_REGISTERS> v{};
    const int exception = mscu.read(address, count, v.data());
    if (exception == 0) std::copy_n(v.data(), count, map->tab_registers + (address - ds::Mscu::kFirst));
    return exception;
  }
  if (function == MODBUS_FC_WRITE_MULTIPLE_REGISTERS) {
    const int bytes = at(5);
    if (count < 1 || count > MODBUS_MAX_WRITE_REGISTERS || bytes != 2 * count || rc < header + 6 + bytes)
      return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
    std::array<std::uint16_t, MODBUS_MAX_WRITE_REGISTERS> v{};
    for (int k = 0; k < count; ++k)
      v[static_cast<std::size_t>(k)] = static_cast<std::uint16_t>((at(6 + 2 * k) << 8) | at(7 + 2 * k));
    return mscu.write(address, v.data(), count);
  }
  return MODBUS_EXCEPTION_ILLEGAL_FUNCTION;
}

// The Modbus front's thread: select() over the listener and its clients, one request at a time.
class ModbusServer {
 public:
  ModbusServer(modbus_t* ctx, int server, modbus_mapping_t* map, std::shared_ptr<ds::Mscu> mscu, AllowList allow)
      : ctx_(ctx), server_(server), map_(map), mscu_(std::move(mscu)), allow_(std::move(allow)) {
    FD_ZERO(&all_);
    FD_SET(server_, &all_);
    top_ = server_;
  }
  void run() {
    for (;;) {
      fd_set ready = all_;
      if (select(top_ + 1, &ready, nullptr, nullptr, nullptr) < 0) {
        if (errno == EINTR) continue;
        return;
      }
      for (int fd = 0; fd <= top_; ++fd) {
        if (!FD_ISSET(fd, &ready)) continue;
        if (fd == server_)
          accept_one();
        else
          serve(fd);
      }
    }
  }

 private:
  void accept_one() {
    sockaddr_storage peer{};
    socklen_t plen = sizeof peer;
    const int c = accept(server_, reinterpret_cast<sockaddr*>(&peer), &plen);
    if (c < 0) return;
    const boost::asio::ip::address a = peer_address(peer);
    int open = 0;
    for (int k = 0; k <= top_; ++k) open += (k != server_ && FD_ISSET(k, &all_)) ? 1 : 0;
    if (!allow_.allows(a) || open >= kMaxClients || c >= FD_SETSIZE) {
      if (!allow_.allows(a))
        fmt::print(stderr, "dishmotiond: modbus: {} is not an allowed client ({}); closed\n", a.to_string(),
                   allow_.describe());
      close(c);
      return;
    }
    set_send_timeout(c);
    // A request must arrive whole once it has begun: 0.5 s between its bytes at most (libmodbus's byte
    // timeout, in serve), so that a partial frame holds the other clients no longer than that.
    FD_SET(c, &all_);
    top_ = std::max(top_, c);
  }
  void drop(int fd) {
    close(fd);
    FD_CLR(fd, &all_);
  }
  void serve(int fd) {
    modbus_set_socket(ctx_, fd);
    modbus_set_byte_timeout(ctx_, 0, 500000);
    const int rc = modbus_receive(ctx_, query_.data());
    if (rc < 0) {
      // The client closed, or sent what is not a Modbus TCP frame, or stopped within one (libmodbus cannot
      // resynchronise): the connection is closed.
      drop(fd);
      return;
    }
    if (rc == 0) return;  // not for this unit
    const int exception = modbus_answer(*mscu_, query_.data(), rc, modbus_get_header_length(ctx_), map_);
    // libmodbus answers from the mapping (a read: the registers just refreshed; a write: echoed).
    const int sent = exception != 0 ? modbus_reply_exception(ctx_, query_.data(), static_cast<unsigned>(exception))
                                    : modbus_reply(ctx_, query_.data(), rc, map_);
    if (sent < 0) drop(fd);
  }

  modbus_t* ctx_;
  int server_;
  modbus_mapping_t* map_;
  std::shared_ptr<ds::Mscu> mscu_;
  AllowList allow_;
  fd_set all_{};
  int top_ = 0;
  std::array<std::uint8_t, MODBUS_TCP_MAX_ADU_LENGTH> query_{};
};

}  // namespace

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
  std::thread([server = std::make_shared<ModbusServer>(ctx, server, map, std::move(mscu), allow)] {
    server->run();
  }).detach();
  return {at.address(), port};
}

}  // namespace dishmotiond
