// bench/ab-kernels.sh's driver: times two versions of the kernel (a and b) alternately, a b b a a b .., on the
// same saved states, and prints each box's minima and medians and the median of the per-round ratios b / a.
// On a shared host the speed of the same binary drifts by 20-40% within minutes; two versions timed a few
// seconds apart in one process see the same drift, so the ratio is steady where the separate figures are not.
// The last column says whether both versions ended every round in the same state, bit for bit.
#include <algorithm>
#include <cstdio>
#include <cstddef>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

double time_a(const std::string& state, long steps, std::size_t& final_state);
double time_b(const std::string& state, long steps, std::size_t& final_state);
std::string state_a(double side);

namespace {

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

std::string read_or_make_state(const std::string& directory, double side) {
  const std::string path = directory + "/box" + std::to_string(static_cast<int>(side)) + ".state";
  if (std::filesystem::exists(path)) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream bytes;
    bytes << in.rdbuf();
    return bytes.str();
  }
  std::fprintf(stderr, "ab: warming up the %g D box (once; kept in %s)\n", side, path.c_str());
  const std::string state = state_a(side);
  std::filesystem::create_directories(directory);
  std::ofstream(path, std::ios::binary) << state;
  return state;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: ab_driver ROUNDS STATE_DIR SIDE:STEPS [SIDE:STEPS ..]\n");
    return 2;
  }
  const int rounds = std::atoi(argv[1]);
  const std::string directory = argv[2];
  std::printf("%-6s %9s %9s %9s %9s %9s %7s %7s  %s\n", "box", "a min", "a med", "b min", "b med", "b/a med",
              "b/a lo", "b/a hi", "same bits");
  for (int k = 3; k < argc; ++k) {
    const std::string spec = argv[k];
    const std::string side_text = spec.substr(0, spec.find(':'));
    const double side = std::atof(side_text.c_str());
    const long steps = std::atol(spec.substr(spec.find(':') + 1).c_str());
    const std::string state = read_or_make_state(directory, side);
    std::vector<double> a, b, ratio;
    bool same_bits = true;
    for (int r = 0; r < rounds; ++r) {
      double ta, tb;
      std::size_t ha = 0, hb = 0;
      if (r % 2 == 0) {
        ta = time_a(state, steps, ha);
        tb = time_b(state, steps, hb);
      } else {
        tb = time_b(state, steps, hb);
        ta = time_a(state, steps, ha);
      }
      a.push_back(ta);
      b.push_back(tb);
      ratio.push_back(tb / ta);
      same_bits = same_bits && ha == hb;
    }
    std::printf("%-6s %9.1f %9.1f %9.1f %9.1f %9.3f %7.3f %7.3f  %s\n",
                (side_text + " D").c_str(), *std::min_element(a.begin(), a.end()), median(a),
                *std::min_element(b.begin(), b.end()), median(b), median(ratio),
                *std::min_element(ratio.begin(), ratio.end()), *std::max_element(ratio.begin(), ratio.end()),
                same_bits ? "yes" : "no");
  }
  return 0;
}
