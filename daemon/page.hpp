#pragma once
// The operator's page (docs/service.md): the files that dishmotiond serves at `/`, embedded at build time
// (daemon/CMakeLists.txt), and the headers that go with them.
#include <string_view>

namespace dishmotiond {

struct Asset {
  std::string_view path;          // "/", "/app.js", …
  std::string_view content_type;  // with its charset
  std::string_view body;
};

// The page's file at `path` (the request's path, without the query), or nullptr.
const Asset* find_asset(std::string_view path);

// The Content-Security-Policy of every answer: the page's own scripts and styles only (no inline script, no
// eval, no other origin), its API and stream on the same origin, no frames, no forms, no plugins.
inline constexpr std::string_view kContentSecurityPolicy =
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
    "base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

}  // namespace dishmotiond
