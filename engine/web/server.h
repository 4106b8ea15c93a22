// The web status page over HTTP (cpp-httplib): the page (engine/web/assets, compiled in), Debian's Chart.js,
// the /api/ endpoints of api.h and, only under `run --serve`, POST /api/stop guarded by a token printed in the
// terminal. Binds 127.0.0.1 unless told otherwise; the database is opened read-only, so the writer is never blocked.
#pragma once

#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include "engine/web/api.h"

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

// `shearstudy serve`: prints the URL, serves until SIGINT or SIGTERM, and returns 0 then; 2 (nothing served) when
// the database is missing or not a shearstudy results store, or the address cannot be bound.
int serve_command(const ServeOptions& options);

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
