// The web server under hostile requests, through the real binary and raw bytes over a socket: bytes that are
// not UTF-8 anywhere in a request, requests httplib cannot parse, bodies that are never announced, Host headers
// of other sites (DNS rebinding) and framing get a 4xx (or 503) with a JSON error, and the server goes on;
// `serve --bind ""` and `run --bind` are checked as flags; a database deleted or replaced under `serve` is said.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <optional>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "tests/test_support.h"

namespace shearstudy {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using testing_support::ChildProcess;
using testing_support::ChildSetup;
using testing_support::TemporaryDirectory;
using testing_support::run_binary;
using testing_support::write_file;

// The binary started in the background in `dir`, its output in files beside the directory.
std::unique_ptr<ChildProcess> start_binary(const std::vector<std::string>& args, const TemporaryDirectory& dir,
                                           const std::string& name) {
  std::vector<std::string> argv{SHEARSTUDY_BINARY};
  argv.insert(argv.end(), args.begin(), args.end());
  ChildSetup setup;
  setup.cwd = dir.path();
  setup.out = dir.path().string() + "." + name + ".stdout";
  setup.err = dir.path().string() + "." + name + ".stderr";
  setup.limits.alarm_s = 600;
  return std::make_unique<ChildProcess>(argv, setup);
}

// The port of the first "http://HOST:PORT/" the process prints.
int wait_for_port(ChildProcess& process) {
  const std::regex url(R"(http://[0-9.]+:([0-9]+)/)");
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < until && process.running()) {
    std::smatch match;
    const std::string text = process.out() + process.err();
    if (std::regex_search(text, match, url)) return std::stoi(match[1]);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  throw std::runtime_error("no URL printed: " + process.out() + process.err());
}

struct RawAnswer {
  int status = 0;  // 0: no answer (the connection closed or timed out first)
  std::string head, body;
  double seconds = 0;
};

// Sends `bytes` to 127.0.0.1:port as they are and reads one answer, until the server closes or `timeout` passes.
// The sending side stays open, as a browser's does (httplib writes nothing to a client that has shut it).
RawAnswer http_exchange(int port, const std::string& bytes, double timeout = 10) {
  const auto start = std::chrono::steady_clock::now();
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  if (s < 0) throw std::runtime_error("socket failed");
  timeval limit{static_cast<time_t>(timeout), static_cast<suseconds_t>(1e6 * (timeout - static_cast<int>(timeout)))};
  ::setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &limit, sizeof limit);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(s, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
    ::close(s);
    throw std::runtime_error("connect failed");
  }
  std::size_t sent = 0;
  while (sent < bytes.size()) {
    const ssize_t n = ::send(s, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;
    sent += static_cast<std::size_t>(n);
  }
  std::string text;
  char buffer[4096];
  for (ssize_t n; (n = ::recv(s, buffer, sizeof buffer, 0)) > 0;) {
    text.append(buffer, static_cast<std::size_t>(n));
    // One answer is enough: its head and as many bytes of body as it announces.
    const auto end = text.find("\r\n\r\n");
    if (end == std::string::npos) continue;
    std::smatch length;
    const std::string head = text.substr(0, end);
    if (std::regex_search(head, length, std::regex("Content-Length: ([0-9]+)")) &&
        text.size() >= end + 4 + std::stoul(length[1]))
      break;
  }
  ::close(s);
  RawAnswer answer;
  answer.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const auto end = text.find("\r\n\r\n");
  if (!text.starts_with("HTTP/1.1 ") || end == std::string::npos) return answer;
  answer.status = std::stoi(text.substr(9, 3));
  answer.head = text.substr(0, end);
  answer.body = text.substr(end + 4);
  return answer;
}

std::string get(const std::string& target, int port, const std::string& more_headers = "") {
  return fmt::format("GET {} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\n{}Connection: close\r\n\r\n", target, port,
                     more_headers);
}

// A 4xx (or the `status` given) whose body is a JSON object with a short "error".
::testing::AssertionResult json_error(const RawAnswer& answer, int low = 400, int high = 499) {
  if (answer.status < low || answer.status > high)
    return ::testing::AssertionFailure() << "status " << answer.status << ": " << answer.head << "\n" << answer.body;
  const json body = json::parse(answer.body, nullptr, false);
  if (!body.is_object() || !body.contains("error") || !body["error"].is_string())
    return ::testing::AssertionFailure() << "not a JSON error: " << answer.body;
  if (body["error"].get<std::string>().size() > 200)
    return ::testing::AssertionFailure() << "error longer than 200 bytes: " << answer.body;
  if (answer.head.find("Content-Type: application/json") == std::string::npos)
    return ::testing::AssertionFailure() << "not application/json: " << answer.head;
  return ::testing::AssertionSuccess();
}

// One database made by a tiny study, served by `shearstudy serve` for the suite.
class WebHostileServe : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TemporaryDirectory("web_hostile");
    write_file(*dir_ / "tiny.json",
               testing_support::tiny_study("tiny", json::array({0.5, 0.6}), json::array({1e3})).dump());
    const auto made = run_binary({"run", "tiny.json", "--db", "web.sqlite", "--threads", "2", "--quiet"}, dir_->path());
    ASSERT_EQ(made.status, 0) << made.err;
    server_ = start_binary({"serve", "--db", "web.sqlite", "--port", "0"}, *dir_, "serve").release();
    port_ = wait_for_port(*server_);
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  // The server still answers a plain request with 200 and JSON.
  static ::testing::AssertionResult still_serving() {
    if (!server_->running()) return ::testing::AssertionFailure() << "the server ended: " << server_->err();
    const RawAnswer answer = http_exchange(port_, get("/api/study", port_));
    if (answer.status != 200 || !json::parse(answer.body, nullptr, false).is_object())
      return ::testing::AssertionFailure() << "status " << answer.status << ": " << answer.body;
    return ::testing::AssertionSuccess();
  }

  static inline TemporaryDirectory* dir_ = nullptr;
  static inline ChildProcess* server_ = nullptr;
  static inline int port_ = 0;
};

TEST_F(WebHostileServe, BytesThatAreNotUtf8InTheRequestLineGetA4xxAndTheServerGoesOn) {
  const std::string host = fmt::format("Host: 127.0.0.1:{}\r\n", port_);
  const std::vector<std::string> requests = {
      get("/%ff", port_),
      get("/\xff", port_),
      get("/%c0%ae%c0%ae/x", port_),
      get("/api/%ff", port_),
      get("/%ff?x=%fe", port_),
      "G\xffT / HTTP/1.1\r\n" + host + "\r\n",
      "\xff\xfe\xfd /%ff HTTP/1.1\r\n" + host + "\r\n",
      "GET /%ff HTTP/1.\xff\r\n" + host + "\r\n",
      "GET /%ff HTTP/1.1\r\nHost\xff 127.0.0.1\r\n\r\n",
      "GET /%00 HTTP/1.1\r\n" + host + "\r\n",
      "POST /\xff HTTP/1.1\r\n" + host + "Content-Length: 2\r\n\r\n\xff\xfe",
      "PUT /%ff HTTP/1.1\r\n" + host + "Content-Length: 1\r\n\r\n\xff",
      "DELETE /%ff HTTP/1.1\r\n" + host + "\r\n",
      "PATCH /%ff HTTP/1.1\r\n" + host + "Content-Length: 0\r\n\r\n",
      "OPTIONS /%ff HTTP/1.1\r\n" + host + "\r\n",
      "TRACE /%ff HTTP/1.1\r\n" + host + "\r\n",
      "CONNECT /%ff HTTP/1.1\r\n" + host + "\r\n",
      "HEAD /%ff HTTP/1.1\r\n" + host + "\r\n",
  };
  for (const std::string& request : requests) {
    const RawAnswer answer = http_exchange(port_, request);
    if (request.starts_with("HEAD ")) {
      EXPECT_EQ(answer.status, 404) << request;  // no body for HEAD
    } else {
      EXPECT_TRUE(json_error(answer)) << testing::PrintToString(request);
    }
    ASSERT_TRUE(still_serving()) << testing::PrintToString(request);
  }
}

TEST_F(WebHostileServe, BytesThatAreNotUtf8InTheQueryGetA400NotA503) {
  for (const std::string target :
       {"/api/run?id=%ff", "/api/runs?study=%c3", "/api/study?study=%c3%28", "/api/run?%ff=1", "/api/run?id=1&%fe=2",
        "/api/transition?quantity=%ff%fe", "/api/transition?study=%80", "/api/sensitivity?study=%ed%a0%80",
        "/api/run?id=\xff", "/api/control?%ff=1", "/api/run?id=%f0%9f%92", "/api/run?id=%00"}) {
    const RawAnswer answer = http_exchange(port_, get(target, port_));
    EXPECT_TRUE(json_error(answer, 400, 400)) << testing::PrintToString(target);
  }
  ASSERT_TRUE(still_serving());
}

TEST_F(WebHostileServe, HeadersAndBodiesOfAnyBytesGetAnAnswer) {
  // Headers the server does not read, of any bytes: the page is served.
  const RawAnswer odd_header = http_exchange(port_, get("/api/study", port_, "X-Thing: \xff\xfe\x01\r\nCookie: \xc3\r\n"));
  EXPECT_EQ(odd_header.status, 200) << odd_header.body;
  // A request of `method` and `target` with `headers` (after the Host) and `body`.
  const auto request_of = [this](const char* method, const std::string& target, const std::string& headers,
                                 const std::string& body) {
    return fmt::format("{} {} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\n{}\r\n{}", method, target, port_, headers, body);
  };
  for (const std::string& request : {
           // a request line too long, a Range that cannot be one, a body longer than the server takes, bodies
           // that cannot be read
           get(fmt::format("/{}", std::string(9000, '\xff')), port_),
           request_of("GET", "/", "Range: bytes=\xff-\r\n", ""),
           // ranges of errors: the whole JSON error, not a cut of it
           request_of("GET", "/%ff", "Range: bytes=0-3\r\n", ""),
           request_of("GET", "/api/run?id=%ff", "Range: bytes=2-5\r\n", ""),
           request_of("GET", "/api/run?id=x", "Range: bytes=0-1,4-6\r\n", ""),
           request_of("POST", "/api/stop", "Content-Length: 100000\r\n", std::string(100000, '\xff')),
           request_of("POST", "/api/stop", "Transfer-Encoding: chunked\r\n", "zz\r\n\xff\r\n0\r\n\r\n"),
           request_of("PUT", "/%ff", "Transfer-Encoding: chunked\r\n", "zz\r\n\xff\r\n0\r\n\r\n"),
           request_of("POST", "/\xff", "Content-Length: 5000\r\n", std::string(5000, '\xfe')),
           request_of("POST", "/api/stop", "Content-Type: multipart/form-data\r\nContent-Length: 3\r\n", "\xff\xff\xff"),
           request_of("POST", "/api/stop", "Content-Type: application/x-www-form-urlencoded\r\nContent-Length: 6\r\n",
                      "%ff=%c3"),
       }) {
    const RawAnswer answer = http_exchange(port_, request);
    EXPECT_TRUE(json_error(answer)) << testing::PrintToString(request.substr(0, 200));
    ASSERT_TRUE(still_serving());
  }
}

TEST_F(WebHostileServe, APostWithoutABodyIsAnsweredAtOnce) {
  // curl -X POST sends neither Content-Length nor a body, and keeps the connection open for the answer.
  for (const std::string target : {"/api/stop", "/api/run", "/%ff"}) {
    const RawAnswer answer =
        http_exchange(port_, fmt::format("POST {} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\n\r\n", target, port_),
                 /*timeout=*/3);
    EXPECT_EQ(answer.status, 405) << target << ": " << answer.body;
    EXPECT_TRUE(json_error(answer)) << target;
  }
  ASSERT_TRUE(still_serving());
}

TEST_F(WebHostileServe, RequestsForAnotherSitesHostAreRefused) {
  // A page of evil.example whose name resolves to 127.0.0.1 (DNS rebinding) sends its own name as Host.
  const std::vector<std::string> refused = {
      fmt::format("evil.example:{}", port_), "evil.example", fmt::format("127.0.0.1:{}", port_ + 1),
      "127.0.0.1", fmt::format("localhost.:{}", port_), fmt::format("::1:{}", port_),
      fmt::format("127.0.0.1.evil.example:{}", port_), fmt::format("[::1:{}", port_), fmt::format(":{}", port_),
      fmt::format("127.0.0.1:{}0", port_), fmt::format("\xff:{}", port_)};
  for (const std::string& host : refused)
    for (const std::string target : {"/", "/api/study", "/api/runs", "/chart.js"}) {
      const RawAnswer answer =
          http_exchange(port_, fmt::format("GET {} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n", target, host));
      EXPECT_TRUE(json_error(answer, 403, 403)) << testing::PrintToString(host) << " " << target;
    }
  for (const std::string& host : {fmt::format("127.0.0.1:{}", port_), fmt::format("localhost:{}", port_),
                                 fmt::format("LocalHost:{}", port_), fmt::format("[::1]:{}", port_)}) {
    const RawAnswer answer =
        http_exchange(port_, fmt::format("GET /api/study HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n", host));
    EXPECT_EQ(answer.status, 200) << host << ": " << answer.body;
  }
  // No Host in HTTP/1.1 (or an empty one), or two of them: 400. HTTP/1.0 may leave it out.
  EXPECT_TRUE(json_error(http_exchange(port_, "GET /api/study HTTP/1.1\r\nConnection: close\r\n\r\n"), 400, 400));
  EXPECT_TRUE(json_error(http_exchange(port_, "GET /api/study HTTP/1.1\r\nHost: \r\nConnection: close\r\n\r\n"),
                         400, 400));
  EXPECT_TRUE(json_error(http_exchange(port_, fmt::format("GET /api/study HTTP/1.1\r\nHost: 127.0.0.1:{0}\r\nHost: "
                                                     "evil.example:{0}\r\nConnection: close\r\n\r\n",
                                                     port_)),
                         400, 400));
  EXPECT_EQ(http_exchange(port_, "GET /api/study HTTP/1.0\r\n\r\n").status, 200);
  ASSERT_TRUE(still_serving());
}

TEST_F(WebHostileServe, NoOtherSiteMayFrameThePage) {
  for (const std::string target : {"/", "/api/study", "/no/such/page"}) {
    const RawAnswer answer = http_exchange(port_, get(target, port_));
    EXPECT_NE(answer.head.find("X-Frame-Options: DENY"), std::string::npos) << target << ": " << answer.head;
    std::smatch policy;
    ASSERT_TRUE(std::regex_search(answer.head, policy, std::regex("Content-Security-Policy: ([^\r]*)"))) << target;
    EXPECT_NE(policy[1].str().find("frame-ancestors 'none'"), std::string::npos) << policy[1];
    EXPECT_NE(policy[1].str().find("default-src 'self'"), std::string::npos) << policy[1];
  }
}

TEST(WebHostileFlags, AnEmptyBindIsRefusedByServeAndRun) {
  TemporaryDirectory dir("web_hostile_bind");
  write_file(dir / "tiny.json", testing_support::tiny_study("tiny", json::array({0.5}), json::array({1e3})).dump());
  const auto before = testing_support::directory_state(dir.path());
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"serve", "--db", "x.sqlite", "--port", "0", "--bind", ""},
        std::vector<std::string>{"serve", "--db", "x.sqlite", "--bind", " 127.0.0.1"},
        std::vector<std::string>{"serve", "--db", "x.sqlite", "--bind", "127.0.0.1\n"},
        std::vector<std::string>{"run", "tiny.json", "--db", "t.sqlite", "--serve", "0", "--bind", ""},
        std::vector<std::string>{"run", "tiny.json", "--db", "t.sqlite", "--bind", "127.0.0.1"}}) {
    const auto result = run_binary(args, dir.path());
    EXPECT_EQ(result.status, 2) << testing::PrintToString(args) << ": " << result.err;
    const auto lines = testing_support::lines_of(result.err);
    ASSERT_EQ(lines.size(), 1u) << result.err;
    EXPECT_NE(lines[0].find("--bind"), std::string::npos) << lines[0];
    EXPECT_EQ(result.out, "");
  }
  EXPECT_TRUE(testing_support::changes(before, testing_support::directory_state(dir.path())).empty());
}

TEST(WebHostileFlags, RunServeListensWhereBindSays) {
  TemporaryDirectory dir("web_hostile_run_bind");
  write_file(dir / "tiny.json", testing_support::tiny_study("tiny", json::array({0.5}), json::array({1e3})).dump());
  // An address that is not this machine's refuses the run before anything is written.
  const auto before = testing_support::directory_state(dir.path());
  const auto foreign = run_binary({"run", "tiny.json", "--db", "t.sqlite", "--serve", "0", "--bind", "192.0.2.1"},
                                  dir.path());
  EXPECT_EQ(foreign.status, 2) << foreign.err;
  EXPECT_NE(foreign.err.find("192.0.2.1"), std::string::npos) << foreign.err;
  EXPECT_TRUE(testing_support::changes(before, testing_support::directory_state(dir.path())).empty());
  // 127.0.0.2 is loopback too, and not the default: the URL and the answers come from it.
  const auto served = run_binary({"run", "tiny.json", "--db", "t.sqlite", "--serve", "0", "--bind", "127.0.0.2"},
                                 dir.path());
  EXPECT_EQ(served.status, 0) << served.err;
  EXPECT_TRUE(std::regex_search(served.out + served.err, std::regex(R"(http://127\.0\.0\.2:[0-9]+/)")))
      << served.out << served.err;
}

// A study whose runs take many seconds (max_strain far beyond min_strain's reach of steady state).
json slow_study() {
  json study = testing_support::tiny_study("slow", json::array({0.5, 0.55}), json::array({1e3}));
  study["base"]["max_strain"] = 400;
  study["base"]["min_strain"] = 400;
  return study;
}

TEST(WebHostileRunServe, StopTakesAPostWithoutABodyAndRefusesWrongTokensAndHosts) {
  TemporaryDirectory dir("web_hostile_stop");
  write_file(dir / "slow.json", slow_study().dump());
  const auto run = start_binary({"run", "slow.json", "--db", "slow.sqlite", "--threads", "1", "--serve", "0"}, dir,
                                "run");
  const int port = wait_for_port(*run);
  std::smatch token;
  std::string printed;
  for (int i = 0; i < 500 && !std::regex_search(printed, token, std::regex("token ([0-9a-f]{32})")); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    printed = run->err();
  }
  ASSERT_FALSE(token.empty()) << printed;
  const std::string right = token[1].str();
  // As curl -X POST [-H "X-Stop-Token: T"] sends it: no Content-Length, no body, the connection left open.
  const auto post = [port](const std::string& headers) {
    return http_exchange(port, fmt::format("POST /api/stop HTTP/1.1\r\nHost: 127.0.0.1:{}\r\n{}\r\n", port, headers),
                    /*timeout=*/3);
  };
  for (const std::string& headers : {std::string(), std::string("X-Stop-Token: \r\n"),
                                    std::string("X-Stop-Token: ") + std::string(32, 'a') + "\r\n",
                                    "X-Stop-Token: " + right.substr(0, 31) + "\xff\r\n",
                                    "X-Stop-Token: " + right + "0\r\n", "X-Stop-Token: " + right + "\r\nX-Stop-Token: x\r\n" }) {
    const RawAnswer refused = post(headers);
    EXPECT_TRUE(json_error(refused, 403, 403)) << testing::PrintToString(headers);
    EXPECT_LT(refused.seconds, 2.5) << testing::PrintToString(headers);
  }
  // The right token from a page of another site (its Host) is refused as well.
  const RawAnswer rebound = http_exchange(
      port, fmt::format("POST /api/stop HTTP/1.1\r\nHost: evil.example:{}\r\nX-Stop-Token: {}\r\n\r\n", port, right),
      3);
  EXPECT_TRUE(json_error(rebound, 403, 403));
  EXPECT_TRUE(run->running()) << run->err();
  const RawAnswer stopped = post("X-Stop-Token: " + right + "\r\n");
  EXPECT_EQ(stopped.status, 200) << stopped.head << stopped.body;
  EXPECT_EQ(json::parse(stopped.body, nullptr, false), json({{"stopping", true}}));
  EXPECT_EQ(run->wait(std::chrono::seconds(120)), 130) << run->err();  // as after the first SIGINT
  EXPECT_GE(testing_support::count(dir / "slow.sqlite", "select count(*) from runs where status = 'interrupted'"), 1);
}

TEST(WebHostileRunServe, RawBytesThatAreNotUtf8DoNotEndARunningStudy) {
  TemporaryDirectory dir("web_hostile_run_bytes");
  write_file(dir / "slow.json", slow_study().dump());
  const auto run = start_binary({"run", "slow.json", "--db", "slow.sqlite", "--threads", "1", "--serve", "0"}, dir,
                                "run");
  const int port = wait_for_port(*run);
  for (const std::string& request :
       {get("/%ff", port), get("/%c0%ae%c0%ae/x", port), get("/api/run?id=%ff", port),
        fmt::format("G\xffT / HTTP/1.1\r\nHost: 127.0.0.1:{}\r\n\r\n", port)})
    EXPECT_TRUE(json_error(http_exchange(port, request))) << testing::PrintToString(request);
  EXPECT_TRUE(run->running()) << run->err();
  run->signal(SIGINT);
  EXPECT_EQ(run->wait(std::chrono::seconds(120)), 130) << run->err();
  // Stopped as a signal stops it: no run left `running`, and no lock behind.
  EXPECT_EQ(testing_support::count(dir / "slow.sqlite", "select count(*) from runs where status = 'running'"), 0);
  EXPECT_FALSE(fs::exists(dir / "slow.sqlite.lock"));
}

TEST(WebHostileDatabase, ADatabaseDeletedOrReplacedUnderServeIsSaidAnd503) {
  TemporaryDirectory dir("web_hostile_replaced");
  write_file(dir / "tiny.json", testing_support::tiny_study("tiny", json::array({0.5}), json::array({1e3})).dump());
  ASSERT_EQ(run_binary({"run", "tiny.json", "--db", "a.sqlite", "--quiet"}, dir.path()).status, 0);
  for (const std::string change : {"deleted", "replaced"}) {
    fs::remove(dir / "served.sqlite");
    fs::copy_file(dir / "a.sqlite", dir / "served.sqlite");
    const auto server = start_binary({"serve", "--db", "served.sqlite", "--port", "0"}, dir, change);
    const int port = wait_for_port(*server);
    ASSERT_EQ(http_exchange(port, get("/api/study", port)).status, 200);
    if (change == "deleted") {
      fs::remove(dir / "served.sqlite");
    } else {
      fs::copy_file(dir / "a.sqlite", dir / "other.sqlite", fs::copy_options::overwrite_existing);
      fs::rename(dir / "other.sqlite", dir / "served.sqlite");
    }
    for (const std::string target : {"/api/study", "/api/runs", "/api/run?id=1", "/api/transition"}) {
      const RawAnswer answer = http_exchange(port, get(target, port));
      ASSERT_TRUE(json_error(answer, 503, 503)) << change << " " << target;
      const std::string message = json::parse(answer.body)["error"];
      EXPECT_NE(message.find("served.sqlite"), std::string::npos) << message;
      EXPECT_NE(message.find(change), std::string::npos) << message;
    }
    EXPECT_EQ(http_exchange(port, get("/", port)).status, 200);  // the page itself, which shows the message
    ASSERT_TRUE(server->running());
    // Said on stderr once, however many requests met it.
    const std::string err = server->err();
    std::size_t said = 0;
    for (std::size_t at = 0; (at = err.find(change, at)) != std::string::npos; ++at) ++said;
    EXPECT_EQ(said, 1u) << err;
  }
}

}  // namespace
}  // namespace shearstudy
