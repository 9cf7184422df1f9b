// A client of dishmotiond's API (docs/service.md, "API"): one HTTP request at a time, and the WebSocket
// stream on a thread of its own that reconnects. For the fronts that are clients of a service rather than
// part of it (the Tango device server, the INDI driver): they translate, the service decides. Beast stays in
// the .cpp.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

namespace dishmotion::api {

// "http://HOST:PORT[/…]", the only form the service serves. Throws std::invalid_argument naming the URL.
struct Endpoint {
  std::string host, port;
  static Endpoint parse(const std::string& url);
};

// The token's first line (the service writes 32 hex digits, mode 0600). Throws std::runtime_error naming the
// file when it cannot be read or is empty.
std::string read_token(const std::string& path);

// The service did not answer (refused, reset, timed out, not HTTP): the message says which and where.
struct Unreachable : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// A command's answer (POST /api/v1/commands). `http_status` 200 with `accepted` or `rejected`; 400
// (malformed: `reason` is the service's error), 401 (token), 413 otherwise.
struct [[nodiscard]] Answer {
  int http_status = 0;
  bool accepted = false;
  long id = -1;
  std::string reason;      // the service's reason when rejected or malformed
  std::string code;        // the refusal's code (docs/service.md "Refusal codes") when rejected or malformed
  std::string refused_by;  // "state" or "values" when rejected
  nlohmann::json body;     // the answer as the service sent it
};

class Client {
 public:
  // `timeout`: for the whole of one request (connect, send, answer).
  Client(const std::string& url, std::string token, std::chrono::milliseconds timeout);

  const std::string& url() const { return url_; }
  const Endpoint& endpoint() const { return endpoint_; }

  // GET: the JSON body. Throws Unreachable, or std::runtime_error on a status other than 200 (with the body).
  nlohmann::json get(const std::string& target) const;
  // POST /api/v1/commands {"command", "args"} with the token. Throws Unreachable; every answer is returned.
  Answer command(const std::string& name, const nlohmann::json& args) const;

 private:
  std::pair<int, std::string> request(bool post, const std::string& target, const std::string& body) const;

  std::string url_;
  Endpoint endpoint_;
  std::string token_;
  std::chrono::milliseconds timeout_;
};

// GET /api/v1/stream: its messages (`status`, `sample`, `event`, as JSON) to `on_message`, and the link's
// state to `on_link` (true when the handshake is done; false with the reason on every failure), both called
// on the stream's own thread. Lost (refused, closed, no message for `idle`: the service sends samples at its
// telemetry rate), it retries every `retry`. The destructor stops the thread and waits for it.
class Stream {
 public:
  using OnMessage = std::function<void(const nlohmann::json&)>;
  using OnLink = std::function<void(bool up, const std::string& why)>;
  Stream(const std::string& url, const std::string& token, OnMessage on_message, OnLink on_link,
         std::chrono::milliseconds retry = std::chrono::seconds(1),
         std::chrono::milliseconds idle = std::chrono::seconds(3));
  ~Stream();
  Stream(const Stream&) = delete;
  Stream& operator=(const Stream&) = delete;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dishmotion::api
