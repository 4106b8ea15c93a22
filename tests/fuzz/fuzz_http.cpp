// libFuzzer target: bytes as what a client sends the web server, answered by the routes, Host check, query
// parsing and error answers of engine/web/server.cpp over the real StatusApi of a results database
// (SHEARSTUDY_FUZZ_DB names it; docs/reliability.md says how to make one). Up to four requests of one kept-alive
// connection per input. Nothing may throw out, and every answer must start with a status line; a 5xx (a handler
// threw, or a request reached the store as an error) or an error that is not JSON {"error": "..."} is a finding.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include <httplib.h>
#include <nlohmann/json.hpp>

#include "engine/web/api.h"
#include "engine/web/server.h"

using namespace shearstudy;

namespace {

// One connection's bytes in memory: reads take from the input, writes collect the answers.
class MemoryStream : public httplib::Stream {
 public:
  explicit MemoryStream(std::string_view input) : input_(input) {}
  bool is_readable() const override { return true; }
  bool is_writable() const override { return true; }
  ssize_t read(char* buffer, std::size_t size) override {
    const std::size_t n = std::min(size, input_.size());
    input_.copy(buffer, n);
    input_.remove_prefix(n);
    return static_cast<ssize_t>(n);
  }
  ssize_t write(const char* data, std::size_t size) override {
    output_.append(data, size);
    return static_cast<ssize_t>(size);
  }
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = "127.0.0.1";
    port = 40000;
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip = "127.0.0.1";
    port = 8080;
  }
  socket_t socket() const override { return 0; }
  bool exhausted() const { return input_.empty(); }
  std::string& output() { return output_; }

 private:
  std::string_view input_;
  std::string output_;
};

// process_request is protected: the one request of a stream, as a connection's thread answers it.
class FuzzedServer : public httplib::Server {
 public:
  bool answer(httplib::Stream& stream, bool last) {
    bool closed = false;
    return process_request(stream, last, closed, nullptr) && !closed;
  }
};

[[noreturn]] void finding(const std::string& what, const std::string& answer) {
  std::fprintf(stderr, "fuzz_http: %s\n%s\n", what.c_str(), answer.substr(0, 2000).c_str());
  std::abort();
}

// Every answer (httplib's logger sees each as written): no 5xx, and an error's body {"error": "..."} in JSON.
void check_answer(const httplib::Request& request, const httplib::Response& response) {
  const std::string what = request.method.substr(0, 20) + " " + request.path.substr(0, 200);
  if (response.status >= 500) finding("a 5xx answer to " + what, response.body);
  // A client that accepts gzip may get the body compressed (Content-Encoding): the same answer without that
  // request header is the one checked.
  if (response.status >= 400 && !response.body.empty() && !response.has_header("Content-Encoding")) {
    const nlohmann::json parsed = nlohmann::json::parse(response.body, nullptr, false);
    if (!parsed.is_object() || !parsed.contains("error") || !parsed["error"].is_string())
      finding("an error that is not {\"error\": ...} to " + what, response.body);
    if (response.get_header_value("Content-Type") != "application/json")
      finding("an error that is not application/json to " + what, response.body);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static StatusApi* api = [] {
    const char* path = std::getenv("SHEARSTUDY_FUZZ_DB");
    if (!path) {
      std::fprintf(stderr, "fuzz_http: set SHEARSTUDY_FUZZ_DB to a results database (docs/reliability.md)\n");
      std::exit(2);
    }
    return new StatusApi(path);
  }();
  static FuzzedServer* server = [] {
    auto* s = new FuzzedServer;
    s->set_payload_max_length(4096);
    StatusRoutes routes;
    routes.api = api;
    routes.bind = "127.0.0.1";
    routes.port = 8080;
    routes.chart_js = "/* chart.js */";
    // The stop route as under `run --serve`, with a token the fuzzer can find in its dictionary.
    routes.stop_study = [] {};
    routes.token = "0123456789abcdef0123456789abcdef";
    add_status_routes(*s, routes);
    s->set_logger(check_answer);
    return s;
  }();
  MemoryStream stream(std::string_view(reinterpret_cast<const char*>(data), size));
  for (int request = 0; request < 4 && !stream.exhausted(); ++request) {
    const bool more = server->answer(stream, request == 3);
    // An answer was written unless the stream ended before a request line.
    if (!stream.output().empty() && !stream.output().starts_with("HTTP/1.1 "))
      finding("not a status line", stream.output());
    stream.output().clear();
    if (!more) break;
  }
  return 0;
}
