// The web status page over HTTP; see server.h.
#include "engine/web/server.h"

#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <string_view>
#include <thread>

#include <fmt/format.h>
#include <httplib.h>

#include "engine/run/run_options.h"

#ifndef SHEARSTUDY_CHARTJS
#error "SHEARSTUDY_CHARTJS must name Debian's chart.min.js (CMake finds it)"
#endif

namespace shearstudy {

namespace {

struct Asset {
  std::string_view path;
  std::string_view content_type;
  std::string_view text;
};

// engine/web/assets/*, compiled in by CMake (generated/web_assets.inc defines kAssets).
#include "web_assets.inc"

// Threads that answer requests. httplib gives each connection a thread while it is kept alive, so 100 clients
// at once queue behind 16 threads and not behind 64 (docs/performance.md, "The web status page"). Threads that
// wait for a request take no CPU from the simulations.
constexpr std::size_t kServerThreads = 64;

std::string random_token() {
  std::random_device device;  // /dev/urandom
  std::string token;
  for (int i = 0; i < 4; ++i) token += fmt::format("{:08x}", device());
  return token;
}

// Compares every byte, so that the time taken says nothing about how much of a guessed token was right.
bool same_token(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char differ = 0;
  for (std::size_t i = 0; i < a.size(); ++i) differ |= static_cast<unsigned char>(a[i] ^ b[i]);
  return differ == 0;
}

// Debian's cpp-httplib 0.11 is compiled with a listen backlog of 5 (CPPHTTPLIB_LISTEN_BACKLOG), and hides its
// socket: connections beyond five at once have their SYN dropped and retried a second later. The listening
// socket is found by its port and given the system's backlog instead (listen() again only resizes the queue).
void widen_listen_backlog(int port) {
  for (int fd = 0; fd < 4096; ++fd) {
    int listening = 0;
    socklen_t length = sizeof listening;
    if (::getsockopt(fd, SOL_SOCKET, SO_ACCEPTCONN, &listening, &length) != 0 || !listening) continue;
    sockaddr_storage address{};
    socklen_t size = sizeof address;
    if (::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &size) != 0) continue;
    const int bound = address.ss_family == AF_INET    ? ntohs(reinterpret_cast<sockaddr_in*>(&address)->sin_port)
                      : address.ss_family == AF_INET6 ? ntohs(reinterpret_cast<sockaddr_in6*>(&address)->sin6_port)
                                                      : -1;
    if (bound == port) ::listen(fd, SOMAXCONN);
  }
}

// Every part of the query is NAME=VALUE: httplib reads "id=1=2" as id=2, which is better refused.
bool well_formed_query(const std::string& target) {
  const auto question = target.find('?');
  if (question == std::string::npos) return true;
  std::string_view query(target);
  query.remove_prefix(question + 1);
  while (!query.empty()) {
    const std::string_view part = query.substr(0, query.find('&'));
    if (std::count(part.begin(), part.end(), '=') != 1 || part.front() == '=') return false;
    query.remove_prefix(std::min(query.size(), part.size() + 1));
  }
  return true;
}

// At most `limit` bytes of a request's text for a message (a path may be 8 kB long).
std::string clipped(std::string_view text, std::size_t limit = 80) {
  return text.size() <= limit ? std::string(text) : fmt::format("{}...", text.substr(0, limit));
}

// A request's text on stderr: bytes that are not printable ASCII as \xNN, so that a terminal shows what came.
std::string printable(std::string_view text) {
  std::string out;
  for (const char c : text.substr(0, 200)) {
    const auto byte = static_cast<unsigned char>(c);
    if (byte >= 0x20 && byte < 0x7f) out += c;
    else out += fmt::format("\\x{:02x}", byte);
  }
  return out;
}

// Never throws: it is the answer of last resort too. The message may quote a request's bytes (api_error writes
// those that are not UTF-8 as U+FFFD).
void send_error(httplib::Response& response, int status, std::string_view message) noexcept {
  response.status = status;
  try {
    response.set_content(api_error(status, message).body, "application/json");
  } catch (...) {
    response.body = R"({"error":"internal error"})";
  }
}

// A request without Content-Length or Transfer-Encoding has no body (RFC 9112, 6.3); httplib 0.11 would instead
// read until the client closes, and answer 400 after the read timeout. A body that is there is read and dropped
// (413 beyond set_payload_max_length). False, with the response's status set, when it could not be read.
bool drop_body(const httplib::Request& request, const httplib::ContentReader& reader) {
  if (!request.has_header("Content-Length") && !request.has_header("Transfer-Encoding")) return true;
  return reader([](const char*, std::size_t) { return true; });
}

bool is_loopback(std::string_view address) {
  return address == "::1" || address.starts_with("127.");
}

// The host part of an address as a Host header writes it: lower case, an IPv6 address in brackets, an IPv4
// address mapped into IPv6 (a dual-stack socket's view of an IPv4 client) as the IPv4 address.
std::string host_form(std::string address) {
  std::transform(address.begin(), address.end(), address.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (address.starts_with("::ffff:") && address.find('.') != std::string::npos) address.erase(0, 7);
  if (address.find(':') != std::string::npos && !address.starts_with('[')) address = "[" + address + "]";
  return address;
}

// Why a request's Host header does not name this server, or nothing. A page of another site whose name an
// attacker points at this machine (DNS rebinding) reaches the server with that name as its Host; it is refused.
// Accepted: the address it was told to bind (unless a wildcard), the address the connection reached (an IP
// literal, which no other site can be served from) and, on a loopback connection, localhost, 127.0.0.1 and
// [::1]; each with the server's port (no port only for port 80). HTTP/1.0 may leave the header out.
std::optional<std::string> host_problem(const httplib::Request& request, const std::string& bind, int port) {
  const std::size_t count = request.get_header_value_count("Host");
  if (count == 0)
    return request.version == "HTTP/1.0" ? std::nullopt : std::optional<std::string>("a Host header is required");
  if (count > 1) return "one Host header expected, got " + std::to_string(count);
  const std::string value = request.get_header_value("Host");
  // HOST or HOST:PORT, where HOST may be [IPv6].
  const std::size_t host_end = value.starts_with('[') ? value.find(']') + 1 : value.rfind(':');
  std::string host = host_end == 0 || host_end == std::string::npos ? value : value.substr(0, host_end);
  const std::string port_text = host.size() < value.size() ? value.substr(host.size()) : "";
  const bool bare_ipv6 = host.find(':') != std::string::npos && !host.starts_with('[');
  const bool port_matches = port_text.empty() ? port == 80 : port_text == fmt::format(":{}", port);
  host = host_form(host);
  const std::string local = host_form(request.local_addr);
  const bool wildcard = bind == "0.0.0.0" || bind == "::" || bind == "[::]";
  const bool loopback = is_loopback(local.starts_with('[') ? local.substr(1, local.size() - 2) : local);
  const bool known = (!wildcard && host == host_form(bind)) || host == local ||
                     (loopback && (host == "localhost" || host == "127.0.0.1" || host == "[::1]"));
  if (known && port_matches && !host.empty() && !bare_ipv6) return std::nullopt;
  return fmt::format("Host '{}' is not this server ({}:{}); a page of another site cannot read it", clipped(value),
                     wildcard ? local : host_form(bind), port);
}

// A worker that ends a connection on any exception rather than the process: httplib catches what its handlers
// throw, but not what its own parsing and writing might (std::bad_alloc). The connection's socket stays open then.
class GuardedThreadPool : public httplib::TaskQueue {
 public:
  explicit GuardedThreadPool(std::size_t threads) : pool_(threads) {}
  void enqueue(std::function<void()> task) override {
    pool_.enqueue([task = std::move(task)] {
      try {
        task();
      } catch (const std::exception& e) {
        std::fprintf(stderr, "shearstudy: web: a connection ended on an error: %s\n", printable(e.what()).c_str());
      } catch (...) {
        std::fprintf(stderr, "shearstudy: web: a connection ended on an unknown error\n");
      }
    });
  }
  void shutdown() override { pool_.shutdown(); }

 private:
  httplib::ThreadPool pool_;
};

}  // namespace

std::optional<std::string> bind_address_problem(const std::string& bind) {
  if (bind.empty()) return "expected an address to listen on (e.g. 127.0.0.1, ::1, 0.0.0.0), got an empty one";
  for (const char c : bind)
    if (static_cast<unsigned char>(c) <= 0x20 || c == 0x7f)
      return fmt::format("expected an address to listen on, got '{}' (a space or control character)", printable(bind));
  return std::nullopt;
}

DatabaseWatch::DatabaseWatch(std::string path) : path_(std::move(path)) {
  struct stat status {};
  if (::stat(path_.c_str(), &status) != 0)
    throw StoreError(fmt::format("{}: {}", path_, std::strerror(errno)));
  device_ = status.st_dev;
  inode_ = status.st_ino;
}

std::optional<std::string> DatabaseWatch::problem() const {
  struct stat status {};
  std::string problem;
  if (::stat(path_.c_str(), &status) != 0)
    problem = fmt::format("{} was deleted (or moved) after it was opened: restart the server to show it again", path_);
  else if (status.st_dev != device_ || status.st_ino != inode_)
    problem = fmt::format("{} was replaced by another file after it was opened: restart the server to show that one",
                          path_);
  else
    return std::nullopt;
  if (!told_.exchange(true)) fmt::print(stderr, "shearstudy: web: {}; every /api/ request is answered 503\n", problem);
  return problem;
}

void add_status_routes(httplib::Server& http, const StatusRoutes& routes) {
  // Nothing but this server's own files (the icon is an empty data: URL); Chart.js sets inline styles. No
  // other site may frame the page (a click on its stop button must be the user's).
  http.set_default_headers({{"X-Content-Type-Options", "nosniff"},
                            {"X-Frame-Options", "DENY"},
                            {"Content-Security-Policy",
                             "default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; "
                             "frame-ancestors 'none'"},
                            {"Cache-Control", "no-store"}});
  // Before any route, and before a body is read.
  http.set_pre_routing_handler([bind = routes.bind, port = routes.port](const httplib::Request& request,
                                                                        httplib::Response& response) {
    // A Range header is ignored (the whole answer is sent, as RFC 9110 allows): httplib would cut any answer to
    // it, a JSON error into bytes that are not JSON. The request is httplib's own non-const object.
    const_cast<httplib::Request&>(request).ranges.clear();
    const std::optional<std::string> problem = host_problem(request, bind, port);
    if (!problem) return httplib::Server::HandlerResponse::Unhandled;
    send_error(response, request.get_header_value_count("Host") == 1 ? 403 : 400, *problem);
    return httplib::Server::HandlerResponse::Handled;
  });
  for (const Asset& asset : kAssets) {
    std::string path = "/";
    if (asset.path != "index.html") path += asset.path;
    http.Get(path, [asset](const httplib::Request&, httplib::Response& response) {
      response.set_content(asset.text.data(), asset.text.size(), std::string(asset.content_type).c_str());
    });
  }
  http.Get("/chart.js", [chart_js = routes.chart_js](const httplib::Request&, httplib::Response& response) {
    if (chart_js.empty()) return send_error(response, 404, fmt::format("{} is missing", SHEARSTUDY_CHARTJS));
    response.set_content(chart_js, "text/javascript");
  });
  // The page asks for this to know whether to show the stop button.
  const bool can_stop = static_cast<bool>(routes.stop_study);
  http.Get("/api/control", [can_stop](const httplib::Request& request, httplib::Response& response) {
    if (!request.params.empty()) return send_error(response, 400, "/api/control takes no parameters");
    response.set_content(can_stop ? R"({"stop":true})" : R"({"stop":false})", "application/json");
  });
  StatusApi* api = routes.api;
  const DatabaseWatch* database = routes.database;
  http.Get(R"(/api/([a-z_]+))", [api, database](const httplib::Request& request, httplib::Response& response) {
    if (!well_formed_query(request.target))
      return send_error(response, 400, "the query must be NAME=VALUE pairs separated by &");
    if (database)
      if (const std::optional<std::string> problem = database->problem()) return send_error(response, 503, *problem);
    const ApiResponse answer = api->answer(request.matches[1].str(), request.params);
    response.status = answer.status;
    response.set_content(answer.body, "application/json");
  });
  if (routes.stop_study)
    http.Post("/api/stop", [stop_study = routes.stop_study, token = routes.token](
                               const httplib::Request& request, httplib::Response& response,
                               const httplib::ContentReader& reader) {
      if (!drop_body(request, reader))
        return send_error(response, response.status >= 400 ? response.status : 400, "stop: the body could not be read");
      if (token.empty() || request.get_header_value_count("X-Stop-Token") != 1 ||
          !same_token(request.get_header_value("X-Stop-Token"), token))
        return send_error(response, 403, "stop: wrong or missing token (X-Stop-Token, printed by `shearstudy run`)");
      fmt::print(stderr, "shearstudy: stop requested from the web page\n");
      stop_study();
      response.set_content(R"({"stopping":true})", "application/json");
    });
  // Every other request that may carry a body, answered without waiting for one that is not announced.
  const auto not_served = [](const httplib::Request& request, httplib::Response& response,
                             const httplib::ContentReader& reader) {
    if (!drop_body(request, reader))
      return send_error(response, response.status >= 400 ? response.status : 400, "the body could not be read");
    send_error(response, 405, fmt::format("{} {}: not served (only GET, and POST /api/stop under `run --serve`)",
                                          request.method, clipped(request.path)));
  };
  http.Post(R"(/.*)", not_served);
  http.Put(R"(/.*)", not_served);
  http.Patch(R"(/.*)", not_served);
  http.Delete(R"(/.*)", not_served);
  // Anything else that reaches no handler (an unknown path, another method, a request httplib could not parse):
  // a short JSON message. Runs outside httplib's guard of the handlers, so it must not throw.
  // Unhandled: httplib then applies no Range to the message.
  http.set_error_handler(httplib::Server::HandlerWithResponse([](const httplib::Request& request,
                                                                 httplib::Response& response) {
    if (!response.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
    try {
      const std::string what =
          response.status == 404 ? fmt::format("no page {}", clipped(request.path))
          : response.status == 414 ? std::string("the request line is too long")
          : request.method.empty() ? std::string("not an HTTP request")
                                   : fmt::format("{} {}: not served", clipped(request.method, 16), clipped(request.path));
      send_error(response, response.status, what);
    } catch (...) {
      send_error(response, response.status, "not served");
    }
    return httplib::Server::HandlerResponse::Unhandled;
  }));
  // What a handler throws ends that request with a 500, never the process.
  http.set_exception_handler([](const httplib::Request& request, httplib::Response& response,
                                std::exception_ptr thrown) {
    std::string what = "unknown";
    try {
      if (thrown) std::rethrow_exception(thrown);
    } catch (const std::exception& e) {
      what = e.what();
    } catch (...) {
    }
    std::fprintf(stderr, "shearstudy: web: %s %s: %s\n", printable(request.method).c_str(),
                 printable(request.path).c_str(), printable(what).c_str());
    send_error(response, 500, "internal error");
  });
}

struct StatusServer::Impl {
  httplib::Server http;
  std::atomic<bool> listen_returned{false};  // set by the listener thread when listen_after_bind() returns
  std::unique_ptr<StatusApi> api;
  std::optional<DatabaseWatch> database;
};

StatusServer::StatusServer(const std::string& bind, int port) : impl_(std::make_unique<Impl>()), bind_(bind) {
  httplib::Server& http = impl_->http;
  // SO_REUSEADDR (a restart need not wait for the old connections to time out) but not httplib's SO_REUSEPORT,
  // with which a second server on the same port would share it silently instead of being refused.
  http.set_socket_options([](socket_t sock) {
    const int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  // httplib sends the headers and the body in two writes: with Nagle's algorithm the body waits for the
  // client's delayed ACK of the headers, 40 ms on Linux. Set on the listening socket, before the bind.
  http.set_tcp_nodelay(true);
  if (port == 0) {
    port_ = http.bind_to_any_port(bind);
    if (port_ < 0)
      throw WebError(fmt::format("cannot listen on {}: not an address of this machine, or no free port", bind));
  } else {
    if (!http.bind_to_port(bind, port))
      throw WebError(fmt::format("cannot listen on {}:{}: the address is in use or not this machine's", bind, port));
    port_ = port;
  }
  widen_listen_backlog(port_);
}

StatusServer::~StatusServer() { stop(); }

std::string StatusServer::url() const {
  const bool v6 = bind_.find(':') != std::string::npos;
  return fmt::format("http://{}{}{}:{}/", v6 ? "[" : "", bind_, v6 ? "]" : "", port_);
}

void StatusServer::start(const std::string& db_path, LiveSource live, std::function<void()> stop_study) {
  impl_->api = std::make_unique<StatusApi>(db_path, std::move(live));
  impl_->database.emplace(db_path);
  StatusRoutes routes;
  routes.api = impl_->api.get();
  routes.database = &*impl_->database;
  routes.bind = bind_;
  routes.port = port_;
  {
    std::ifstream file(SHEARSTUDY_CHARTJS, std::ios::binary);
    std::ostringstream text;
    text << file.rdbuf();
    routes.chart_js = text.str();
    if (routes.chart_js.empty())
      fmt::print(stderr, "shearstudy: warning: {} is missing (Debian's libjs-chart.js): the page draws no plots\n",
                 SHEARSTUDY_CHARTJS);
  }
  if (stop_study) {
    token_ = random_token();
    routes.stop_study = std::move(stop_study);
    routes.token = token_;
  }
  httplib::Server& http = impl_->http;
  http.new_task_queue = [] { return new GuardedThreadPool(kServerThreads); };
  // A client that sends nothing, or stops reading, holds a thread for at most this long.
  http.set_read_timeout(5, 0);
  http.set_write_timeout(5, 0);
  http.set_keep_alive_timeout(2);
  http.set_payload_max_length(4096);  // the one POST carries a token
  add_status_routes(http, routes);
  listener_ = std::thread([this] {
    // The answering threads start from this one and inherit its mask: the stop signals go to the threads of the
    // study. (A client that disconnects mid-response makes send() fail with EPIPE: httplib's Server constructor
    // ignores SIGPIPE for the whole process.)
    sigset_t blocked;
    sigemptyset(&blocked);
    for (int s : {SIGINT, SIGTERM, SIGUSR1}) sigaddset(&blocked, s);
    pthread_sigmask(SIG_BLOCK, &blocked, nullptr);
    impl_->http.listen_after_bind();
    impl_->listen_returned.store(true);
  });
}

void StatusServer::stop() {
  if (!impl_) return;
  // httplib's stop() does nothing until the listener has started to accept; a study that ends (or throws) right
  // after start() would otherwise wait in join() forever.
  while (listener_.joinable() && !impl_->http.is_running() && !impl_->listen_returned.load())
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  impl_->http.stop();
  if (listener_.joinable()) listener_.join();
}

int serve_command(const ServeOptions& options) {
  // SIGINT and SIGTERM are taken by sigwait() below: blocked before any thread starts, so none of them takes one.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  try {
    StatusServer server(options.bind, options.port);
    server.start(options.db_path);
    fmt::print("shearstudy serve: {} on {} (read-only; Ctrl-C stops)\n", options.db_path, server.url());
    std::fflush(stdout);
    int signal = 0;
    sigwait(&stop_signals, &signal);
    server.stop();
  } catch (const StoreError& e) {
    fmt::print(stderr, "shearstudy serve: {}\n", e.what());
    return exit_status::usage;
  } catch (const WebError& e) {
    fmt::print(stderr, "shearstudy serve: {}\n", e.what());
    return exit_status::usage;
  }
  return exit_status::ok;
}

}  // namespace shearstudy
