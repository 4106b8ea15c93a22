// libFuzzer target: bytes as a study file, through load_study_file (the path `run` and `validate` take), must
// never crash, hang or throw: every problem comes back as errors, and a study comes back only without errors.
// A valid study is then used as `run` uses it: labels, canonical JSON and its round trip (which must give the
// same run), descriptions and cost estimates. Seeds: tests/study_corpus and studies/ (docs/reliability.md).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <fmt/format.h>

#include "engine/study/study.h"
#include "engine/study/study_text.h"

using namespace shearstudy;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path =
      (std::filesystem::temp_directory_path() / fmt::format("shearstudy_fuzz_study_{}.json", ::getpid())).string();
  {
    std::ofstream file(path, std::ios::binary | std::ios::trunc);
    file.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  const StudyParseResult result = load_study_file(path);
  if (result.study.has_value() == !result.errors.empty()) std::abort();
  if (!result.study) return 0;
  const Study& study = *result.study;
  run_labels(study);
  std::size_t checked = 0;
  for (const RunSpec& run : study.runs) {
    if (++checked > 1000) break;
    if (!same_run_spec(run_spec_from_json(nlohmann::json::parse(run_spec_to_json(run).dump())), run)) std::abort();
    describe_run(run);
    estimated_cost(run);
  }
  return 0;
}
