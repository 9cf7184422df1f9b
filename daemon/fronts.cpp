#include "fronts.hpp"

#include <boost/asio/write.hpp>

#include <fmt/format.h>
#include <modbus/modbus.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <map>
#include <memory>
#include <thread>
#include <vector>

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
  // An IPv6 address in brackets ("[::1]:8470"), an IPv4 one, or localhost (127.0.0.1); no other name is
  // resolved (an address says exactly where the service listens).
  std::string host = text.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  if (host == "localhost") host = "127.0.0.1";
  boost::system::error_code ec;
  const auto address = boost::asio::ip::make_address(host, ec);
  if (ec || (address.is_v6() && text.front() != '['))
    throw dishmotion::InputError(fmt::format(
        "{} {}: '{}' is not an IP address (IPv4, [IPv6] in brackets, or localhost; names are not resolved)", what,
        text, text.substr(0, colon)));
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
    if (rc < header + 5 || count < 1 || count > MODBUS_MAX_READ_REGISTERS) return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
    std::array<std::uint16_t, MODBUS_MAX_READ_REGISTERS> v{};
    const int exception = mscu.read(address, count, v.data());
    if (exception == 0) std::copy_n(v.data(), count, map->tab_registers + (address - ds::Mscu::kFirst));
    return exception;
  }
  if (function == MODBUS_FC_WRITE_MULTIPLE_REGISTERS) {
    if (rc < header + 6) return MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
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

// The MSCU's Modbus TCP server: one thread, select() over its clients. Each client's frames are assembled here
// from what arrives (the MBAP header's length says where a frame ends), never by a blocking read: a client
// that dribbles its bytes holds no other, and a frame not whole within kFrameSeconds of its first byte drops
// its client. A whole frame is answered by libmodbus from the mapping (modbus_reply, modbus_reply_exception),
// so that whatever it holds (an unknown function, trailing bytes) the next frame starts where it says.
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
      timeval tv{0, 100000};  // the frames' deadlines are checked at least every 100 ms
      if (select(top_ + 1, &ready, nullptr, nullptr, &tv) < 0) {
        if (errno == EINTR) continue;
        return;
      }
      for (int fd = 0; fd <= top_; ++fd) {
        if (!FD_ISSET(fd, &ready)) continue;
        if (fd == server_)
          accept_one();
        else
          receive(fd);
      }
      expire();
    }
  }

 private:
  using Clock = std::chrono::steady_clock;
  static constexpr double kFrameSeconds = 0.5;  // a frame's bytes, from its first to its last
  static constexpr std::size_t kHeader = 7;     // MBAP: transaction, protocol (0), length, unit
  struct Client {
    std::array<std::uint8_t, MODBUS_TCP_MAX_ADU_LENGTH> frame{};
    std::size_t n = 0;         // bytes of the frame so far
    Clock::time_point since;  // its first byte
  };

  void accept_one() {
    sockaddr_storage peer{};
    socklen_t plen = sizeof peer;
    const int c = accept(server_, reinterpret_cast<sockaddr*>(&peer), &plen);
    if (c < 0) return;
    const boost::asio::ip::address a = peer_address(peer);
    if (!allow_.allows(a) || static_cast<int>(clients_.size()) >= kMaxClients || c >= FD_SETSIZE) {
      if (!allow_.allows(a))
        fmt::print(stderr, "dishmotiond: modbus: {} is not an allowed client ({}); closed\n", a.to_string(),
                   allow_.describe());
      close(c);
      return;
    }
    set_send_timeout(c);
    clients_[c] = Client{};
    FD_SET(c, &all_);
    top_ = std::max(top_, c);
  }
  void drop(int fd) {
    close(fd);
    FD_CLR(fd, &all_);
    clients_.erase(fd);
  }
  void expire() {
    const auto now = Clock::now();
    std::vector<int> late;
    for (const auto& [fd, c] : clients_)
      if (c.n > 0 && std::chrono::duration<double>(now - c.since).count() > kFrameSeconds) late.push_back(fd);
    for (const int fd : late) drop(fd);
  }
  // What has arrived from `fd`, without blocking: the frames it completes are answered (at most 16 a
  // wake-up, so that one client's pipeline does not hold the others).
  void receive(int fd) {
    Client& c = clients_[fd];
    for (int frames = 0; frames < 16;) {
      std::size_t need = kHeader;
      if (c.n >= kHeader) need = 6 + (static_cast<std::size_t>(c.frame[4]) << 8 | c.frame[5]);
      const ssize_t r = ::recv(fd, c.frame.data() + c.n, need - c.n, MSG_DONTWAIT);
      if (r == 0 || (r < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) return drop(fd);
      if (r < 0) return;  // nothing more now
      if (c.n == 0) c.since = Clock::now();
      c.n += static_cast<std::size_t>(r);
      if (c.n == kHeader) {
        // Not Modbus TCP (protocol 0, a unit and a function at least, within the largest frame): the stream
        // cannot be resynchronised; the connection is closed.
        const std::size_t length = static_cast<std::size_t>(c.frame[4]) << 8 | c.frame[5];
        if (c.frame[2] != 0 || c.frame[3] != 0 || length < 2 || 6 + length > c.frame.size()) return drop(fd);
      }
      if (c.n < kHeader || c.n < 6 + (static_cast<std::size_t>(c.frame[4]) << 8 | c.frame[5])) continue;
      const int length = static_cast<int>(c.n);
      c.n = 0;
      ++frames;
      modbus_set_socket(ctx_, fd);
      const int exception = modbus_answer(*mscu_, c.frame.data(), length, modbus_get_header_length(ctx_), map_);
      // libmodbus answers from the mapping (a read: the registers just refreshed; a write: echoed).
      const int sent = exception != 0
                           ? modbus_reply_exception(ctx_, c.frame.data(), static_cast<unsigned>(exception))
                           : modbus_reply(ctx_, c.frame.data(), length, map_);
      if (sent < 0) return drop(fd);
    }
  }

  modbus_t* ctx_;
  int server_;
  modbus_mapping_t* map_;
  std::shared_ptr<ds::Mscu> mscu_;
  AllowList allow_;
  fd_set all_{};
  int top_ = 0;
  std::map<int, Client> clients_;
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
