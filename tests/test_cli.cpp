// Bad input for the real binary (SHEARSTUDY_BINARY): the study files, database paths and command lines of
// tests/cli_corpus/cases.json, and every file of tests/study_corpus/bad. Each must fail with a non-zero exit
// status and short error lines on stderr that name the field, file or flag at fault, and leave its working
// directory exactly as it was: no database created, an existing one unchanged byte for byte.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tests/test_support.h"

namespace shearstudy {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace testing_support;

const fs::path kCorpus = fs::path(SHEARSTUDY_TEST_DATA) / "cli_corpus";

// What a case asserts about a failed command.
struct Expectation {
  int status = 2;
  std::size_t lines = 1;
  std::size_t max_line_length = 400;
  std::vector<std::string> names;  // each appears on stderr, and each line names at least one of them
  std::string every_line_names;    // when set, every line contains it (the study file a case runs)
};

void expect_clean_failure(const ProcessResult& result, const Expectation& expected) {
  EXPECT_EQ(result.status, expected.status) << "stderr: " << result.err;
  EXPECT_EQ(result.out, "") << "a refused command prints nothing on stdout";
  const std::vector<std::string> lines = lines_of(result.err);
  EXPECT_EQ(lines.size(), expected.lines) << "stderr: " << result.err;
  for (const std::string& line : lines) {
    EXPECT_LE(line.size(), expected.max_line_length) << "too long to read: " << line;
    if (!expected.names.empty()) {
      EXPECT_TRUE(std::any_of(expected.names.begin(), expected.names.end(),
                              [&](const std::string& name) { return line.find(name) != std::string::npos; }))
          << "names none of " << json(expected.names).dump() << ": " << line;
    }
    if (!expected.every_line_names.empty()) {
      EXPECT_NE(line.find(expected.every_line_names), std::string::npos)
          << "does not name " << expected.every_line_names << ": " << line;
    }
  }
  for (const std::string& name : expected.names)
    EXPECT_NE(result.err.find(name), std::string::npos) << "does not name " << name << ": " << result.err;
}

class CliBadInput : public ::testing::Test {
 protected:
  // One results store that has run studies/tiny_ok.json, copied into the cases that need an existing store.
  static void SetUpTestSuite() {
    root_.emplace("cli");
    const ProcessResult made =
        run_binary({"run", (kCorpus / "studies" / "tiny_ok.json").string(), "--db", "results.sqlite", "--quiet"},
                   root_->fresh("store"));
    store_error_ = made.status == 0 ? "" : "making the store of tiny_ok.json failed: " + made.err;
  }
  static void TearDownTestSuite() { root_.reset(); }

  fs::path case_directory(const std::string& name) { return root_->fresh(name); }

  void set_up(const std::string& setup, const fs::path& dir) {
    const fs::path db = dir / "results.sqlite";
    if (setup.empty()) return;
    if (setup == "plain_file") return write_file(dir / "plain", "a regular file, not a directory\n");
    if (setup == "directory_db") {
      fs::create_directory(db);
      return;
    }
    if (setup == "text_db") return write_file(db, "these are my notes, not a database\n");
    if (setup == "foreign_sqlite") {
      execute(db, "create table notes (x); insert into notes values (1);");
      return;
    }
    ASSERT_EQ(store_error_, "");
    ASSERT_FALSE(fs::exists(*root_ / "store" / "results.sqlite-wal")) << "the store was left with a WAL to copy";
    fs::copy_file(*root_ / "store" / "results.sqlite", db);
    if (setup == "store_of_tiny") return;
    if (setup == "newer_schema") {
      execute(db, "pragma user_version = 99");
      return;
    }
    if (setup == "corrupt_header") {
      std::string bytes = read_file(db);
      bytes.replace(0, 16, "not a database!!");
      return write_file(db, bytes);
    }
    FAIL() << "unknown setup " << setup;
  }

  // Runs one case of cases.json in a fresh directory.
  void run_case(const json& c) {
    const std::string name = c.at("name");
    SCOPED_TRACE("case " + name + (c.contains("pending_fix") ? " (pending: " + c["pending_fix"].get<std::string>() + ")"
                                                             : std::string()));
    const fs::path dir = case_directory(name);
    set_up(c.value("setup", ""), dir);
    if (HasFatalFailure()) return;

    std::vector<std::string> args;
    Expectation expected;
    expected.status = c.value("status", 2);
    expected.lines = c.value("lines", std::size_t{1});
    expected.max_line_length = c.value("max_line_length", std::size_t{400});
    expected.names = c.value("names", std::vector<std::string>{});
    std::string study;
    if (c.contains("study")) {
      study = (kCorpus / "studies" / c["study"].get<std::string>()).string();
      args = {"run", study, "--db", c.value("db", "results.sqlite")};
      for (const std::string& extra : c.value("extra_args", std::vector<std::string>{})) args.push_back(extra);
      if (c.value("validate", true)) expected.every_line_names = study;
    } else {
      for (std::string arg : c.at("args")) {
        if (const auto at = arg.find("{corpus}"); at != std::string::npos) arg.replace(at, 8, kCorpus.string());
        args.push_back(arg);
      }
    }

    const auto before = directory_state(dir);
    expect_clean_failure(run_binary(args, dir), expected);
    EXPECT_EQ(changes(before, directory_state(dir)), std::vector<std::string>{}) << "the command changed its directory";

    if (!study.empty() && c.value("validate", true)) {
      SCOPED_TRACE("validate");
      const ProcessResult validated = run_binary({"validate", study}, dir);
      const int validate_status = c.value("validate_status", 2);
      if (validate_status == 0) {
        EXPECT_EQ(validated.status, 0) << validated.err;
      } else {
        expected.status = validate_status;
        expect_clean_failure(validated, expected);
      }
      EXPECT_EQ(changes(before, directory_state(dir)), std::vector<std::string>{}) << "validate changed its directory";
    }
  }

  static std::vector<json> corpus_cases(bool pending) {
    const json corpus = json::parse(read_file(kCorpus / "cases.json"));
    std::vector<json> cases;
    for (const json& c : corpus.at("cases"))
      if (c.contains("pending_fix") == pending) cases.push_back(c);
    return cases;
  }

  static inline std::optional<TemporaryDirectory> root_;
  static inline std::string store_error_;
};

TEST_F(CliBadInput, CorpusHoldsAtLeastThirtyCasesEachWithAUniqueName) {
  std::vector<std::string> names;
  for (bool pending : {false, true})
    for (const json& c : corpus_cases(pending)) names.push_back(c.at("name"));
  EXPECT_GE(names.size(), 30u);
  std::sort(names.begin(), names.end());
  EXPECT_EQ(std::adjacent_find(names.begin(), names.end()), names.end()) << "two cases share a name";
}

// Every case, including any marked "pending_fix" in cases.json (a case waiting for an engine fix): none is.
TEST_F(CliBadInput, EveryCaseFailsWithShortLinesNamingTheCulpritAndChangesNothing) {
  for (const json& c : corpus_cases(false)) run_case(c);
  EXPECT_TRUE(corpus_cases(true).empty()) << "a case is marked pending_fix";
}

// The parser's corpus through the binary: `run` and `validate` both refuse each file with exit status 2, every
// line of stderr starts with the file's path, the path its .expect file names is among them, and nothing is
// written.
TEST_F(CliBadInput, EveryBadStudyOfTheParserCorpusIsRefusedByRunAndValidate) {
  const fs::path bad = fs::path(SHEARSTUDY_TEST_DATA) / "study_corpus" / "bad";
  std::size_t files = 0;
  for (const auto& entry : fs::directory_iterator(bad)) {
    if (entry.path().extension() != ".json") continue;
    ++files;
    const std::string file = entry.path().string();
    SCOPED_TRACE(file);
    std::string expected_path = lines_of(read_file(fs::path(file).replace_extension(".expect"))).at(0);
    const std::string named = (expected_path.empty() ? "(document)" : expected_path) + ":";
    const fs::path dir = case_directory("parser_" + entry.path().stem().string());
    const auto before = directory_state(dir);
    using Args = std::vector<std::string>;
    for (const Args& args : {Args{"run", file, "--db", "results.sqlite"}, Args{"validate", file}}) {
      const ProcessResult result = run_binary(args, dir);
      EXPECT_EQ(result.status, 2) << args[0] << ": " << result.err;
      EXPECT_EQ(result.out, "") << args[0];
      const std::vector<std::string> lines = lines_of(result.err);
      EXPECT_FALSE(lines.empty()) << args[0];
      for (const std::string& line : lines) EXPECT_TRUE(line.starts_with(file + ": ")) << args[0] << ": " << line;
      EXPECT_NE(result.err.find(": " + named), std::string::npos) << args[0] << " does not name " << named << ": "
                                                                  << result.err;
    }
    EXPECT_EQ(changes(before, directory_state(dir)), std::vector<std::string>{});
  }
  EXPECT_GE(files, 30u);
}

}  // namespace
}  // namespace shearstudy
