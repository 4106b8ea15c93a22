// The web status page over HTTP; see server.h.
#include "engine/web/server.h"

#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <string_view>
#include <thread>

#include <fmt/format.h>
#include <httplib.h>
#include <nlohmann/json.hpp>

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
// at once queue behind 16 threads (p99 0.5-0.7 s in bench/web-load.py) and not behind 64 (p99 0.1-0.2 s).
// Threads that wait for a request take no CPU from the simulations.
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

void send_error(httplib::Response& response, int status, const std::string& message) {
  response.status = status;
  response.set_content(nlohmann::json{{"error", message}}.dump(), "application/json");
}

}  // namespace

struct StatusServer::Impl {
  httplib::Server http;
  std::atomic<bool> listen_returned{false};  // set by the listener thread when listen_after_bind() returns
  std::unique_ptr<StatusApi> api;
  std::string chart_js;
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
    if (port_ < 0) throw WebError(fmt::format("cannot listen on {}: no free port", bind));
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
  {
    std::ifstream file(SHEARSTUDY_CHARTJS, std::ios::binary);
    std::ostringstream text;
    text << file.rdbuf();
    impl_->chart_js = text.str();
    if (impl_->chart_js.empty())
      fmt::print(stderr, "shearstudy: warning: {} is missing (Debian's libjs-chart.js): the page draws no plots\n",
                 SHEARSTUDY_CHARTJS);
  }
  httplib::Server& http = impl_->http;
  StatusApi& api = *impl_->api;
  http.new_task_queue = [] { return new httplib::ThreadPool(kServerThreads); };
  // A client that sends nothing, or stops reading, holds a thread for at most this long.
  http.set_read_timeout(5, 0);
  http.set_write_timeout(5, 0);
  http.set_keep_alive_timeout(2);
  http.set_payload_max_length(4096);  // the one POST carries a token
  // Nothing but this server's own files (the icon is an empty data: URL); Chart.js sets inline styles.
  http.set_default_headers(
      {{"X-Content-Type-Options", "nosniff"},
       {"Content-Security-Policy", "default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'"},
       {"Cache-Control", "no-store"}});
  for (const Asset& asset : kAssets) {
    std::string path = "/";
    if (asset.path != "index.html") path += asset.path;
    http.Get(path, [asset](const httplib::Request&, httplib::Response& response) {
      response.set_content(asset.text.data(), asset.text.size(), std::string(asset.content_type).c_str());
    });
  }
  http.Get("/chart.js", [this](const httplib::Request&, httplib::Response& response) {
    if (impl_->chart_js.empty()) return send_error(response, 404, fmt::format("{} is missing", SHEARSTUDY_CHARTJS));
    response.set_content(impl_->chart_js, "text/javascript");
  });
  // The page asks for this to know whether to show the stop button.
  const bool can_stop = static_cast<bool>(stop_study);
  http.Get("/api/control", [can_stop](const httplib::Request& request, httplib::Response& response) {
    if (!request.params.empty()) return send_error(response, 400, "/api/control takes no parameters");
    response.set_content(nlohmann::json{{"stop", can_stop}}.dump(), "application/json");
  });
  http.Get(R"(/api/([a-z_]+))", [&api](const httplib::Request& request, httplib::Response& response) {
    if (!well_formed_query(request.target))
      return send_error(response, 400, "the query must be NAME=VALUE pairs separated by &");
    const ApiResponse answer = api.answer(request.matches[1].str(), request.params);
    response.status = answer.status;
    response.set_content(answer.body, "application/json");
  });
  if (stop_study)
    http.Post("/api/stop", [this, stop_study](const httplib::Request& request, httplib::Response& response) {
      if (!same_token(request.get_header_value("X-Stop-Token"), token_))
        return send_error(response, 403, "stop: wrong or missing token (X-Stop-Token, printed by `shearstudy run`)");
      fmt::print(stderr, "shearstudy: stop requested from the web page\n");
      stop_study();
      response.set_content(R"({"stopping":true})", "application/json");
    });
  http.Post(R"(/.*)", [](const httplib::Request& request, httplib::Response& response) {
    send_error(response, 405, fmt::format("{} takes no POST", request.path));
  });
  // Anything else that reaches no handler (an unknown path, another method): a short JSON message.
  http.set_error_handler([](const httplib::Request& request, httplib::Response& response) {
    if (!response.body.empty()) return;
    const std::string what = response.status == 404 ? fmt::format("no page {}", request.path)
                                                    : fmt::format("{} {}: not served", request.method, request.path);
    send_error(response, response.status, what);
  });
  http.set_exception_handler([](const httplib::Request&, httplib::Response& response, std::exception_ptr) {
    send_error(response, 500, "internal error");
  });
  if (stop_study) token_ = random_token();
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
