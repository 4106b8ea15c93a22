// The web status page over HTTP (cpp-httplib): the page (engine/web/assets, compiled in), Debian's Chart.js,
// the /api/ endpoints of api.h and, only under `run --serve`, POST /api/stop guarded by a token printed in the
// terminal. Binds 127.0.0.1 unless told otherwise; the database is opened read-only, so the writer is never blocked.
// Any bytes a client sends get an answer (a 4xx and {"error": ...} when they are not a request it serves).
#pragma once

#include <sys/types.h>

#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>

#include "engine/web/api.h"

namespace httplib {
class Server;
}

namespace shearstudy {

// Why the server cannot start: one line naming the address.
class WebError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ServeOptions {
  std::string db_path;
  int port = 8080;  // 0: any free port (the printed URL names it)
  std::string bind = "127.0.0.1";
};

// Why `bind` cannot name an address to listen on (empty, or holding a space or control character, which no
// host name or address does), or nothing. `serve --bind` and `run --bind` refuse such a value.
std::optional<std::string> bind_address_problem(const std::string& bind);

// `shearstudy serve`: prints the URL, serves until SIGINT or SIGTERM, and returns 0 then; 2 (nothing served) when
// the database is missing or not a shearstudy results store, or the address cannot be bound.
int serve_command(const ServeOptions& options);

// The file a server opened, by device and inode: a database deleted or replaced (renamed over) under the server
// is noticed at the next request, which is then answered 503 with a message that says so (on stderr once).
class DatabaseWatch {
 public:
  // Records what `path` is now (StoreError if it is not there).
  explicit DatabaseWatch(std::string path);
  // Nothing while `path` is still the file opened; else why not ("... was deleted ...", "... was replaced ...").
  std::optional<std::string> problem() const;

 private:
  std::string path_;
  dev_t device_ = 0;
  ino_t inode_ = 0;
  mutable std::atomic<bool> told_{false};
};

// What the server answers, on any httplib::Server: the routes, the headers, the Host check and the error
// answers, without a socket of its own (tests/fuzz/fuzz_http.cpp feeds it raw requests). `port` is the one the
// Host header must name; `stop_study` and `token` only under `run --serve`. Everything here must outlive `http`.
struct StatusRoutes {
  StatusApi* api = nullptr;
  const DatabaseWatch* database = nullptr;
  std::string bind;
  int port = 0;
  std::string chart_js;
  std::function<void()> stop_study;
  std::string token;
};
void add_status_routes(httplib::Server& http, const StatusRoutes& routes);

class StatusServer {
 public:
  // Binds the address at once (WebError if it cannot); nothing is answered until start().
  StatusServer(const std::string& bind, int port);
  ~StatusServer();
  StatusServer(const StatusServer&) = delete;
  StatusServer& operator=(const StatusServer&) = delete;

  int port() const { return port_; }
  std::string url() const;

  // Opens the database read-only (StoreError if it cannot) and answers from threads of its own. With
  // `stop_study`, POST /api/stop with the token calls it once.
  void start(const std::string& db_path, LiveSource live = {}, std::function<void()> stop_study = {});
  const std::string& token() const { return token_; }
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string bind_;
  int port_ = 0;
  std::string token_;
  std::thread listener_;
};

}  // namespace shearstudy
