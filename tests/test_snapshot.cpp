// Snapshots read back: the particle file holds every particle once, the contact file exactly the touching pairs
// found by brute force over all periodic and Lees-Edwards images, each segment ends at an image of its second
// particle, the normal forces add up to the kernel's contact stress, and the PNG is a PNG. Through the real
// binary: `snapshot --out` replaces only files an earlier snapshot wrote, never writes through a symbolic link
// and leaves a refused directory unchanged byte for byte.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "engine/cli/snapshot.h"
#include "tests/test_support.h"

namespace shearstudy {
namespace {

// ---- A minimal reader of the ASCII VTK XML PolyData that write_*_vtp produce ----

struct PolyData {
  std::string text;

  std::size_t attribute(const std::string& name) const {
    const std::string key = name + "=\"";
    const std::size_t at = text.find(key, text.find("<Piece"));
    EXPECT_NE(at, std::string::npos) << name;
    return at == std::string::npos ? 0 : std::stoul(text.substr(at + key.size()));
  }
  // The numbers between the opening tag that contains `marker` and the next '<'.
  std::vector<double> numbers_after(const std::string& marker, std::size_t from = 0) const {
    const std::size_t at = text.find(marker, from);
    EXPECT_NE(at, std::string::npos) << marker;
    if (at == std::string::npos) return {};
    const std::size_t begin = text.find('>', at) + 1;
    std::istringstream in(text.substr(begin, text.find('<', begin) - begin));
    return {std::istream_iterator<double>(in), std::istream_iterator<double>()};
  }
  std::vector<double> array(const std::string& name) const { return numbers_after("Name=\"" + name + "\""); }
  std::vector<double> points() const { return numbers_after("<DataArray", text.find("<Points>")); }
};

PolyData read_polydata(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in) << path;
  return {std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>())};
}

// ---- One small sheared scene, snapshotted once for every test ----

class Snapshot : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    SceneParams scene;  // the paper's reference state (C = 0.6, K* = 1e4, e = 0.7, mu = 0.5) in a small box
    scene.box = {5.0, 5.0, 5.0};
    scene.seed = 11;
    sim_ = std::make_unique<Simulation>(scene);
    sim_->advance(std::llround(0.5 / (sim_->dt() * sim_->box().shear_rate)));
    dir_.emplace("snapshot_test");
    files_ = write_snapshot(*sim_, (*dir_ / "small").string(), 0, false);
  }
  static void TearDownTestSuite() {
    dir_.reset();
    sim_.reset();
  }
  static inline std::unique_ptr<Simulation> sim_;
  static inline std::optional<testing_support::TemporaryDirectory> dir_;
  static inline SnapshotFiles files_;
};

TEST_F(Snapshot, ParticleFileHoldsEveryParticleOnceWithItsDiameterAndLabFrameVelocity) {
  const Particles& p = sim_->particles();
  const std::size_t n = p.size();
  const PolyData file = read_polydata(files_.particles);
  ASSERT_EQ(file.attribute("NumberOfPoints"), n);
  EXPECT_EQ(file.attribute("NumberOfVerts"), n);
  const std::vector<double> points = file.points(), diameter = file.array("diameter"), id = file.array("id");
  const std::vector<double> velocity = file.array("velocity"), peculiar = file.array("peculiar_velocity");
  ASSERT_EQ(points.size(), 3 * n);
  ASSERT_EQ(diameter.size(), n);
  ASSERT_EQ(id.size(), n);
  ASSERT_EQ(velocity.size(), 3 * n);
  ASSERT_EQ(peculiar.size(), 3 * n);
  std::set<double> ids(id.begin(), id.end());
  EXPECT_EQ(ids.size(), n);
  EXPECT_EQ(*ids.begin(), 0.0);
  EXPECT_EQ(*ids.rbegin(), static_cast<double>(n - 1));
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_GE(diameter[i], 0.9 * (1 - 1e-3));
    EXPECT_LE(diameter[i], 1.1 * (1 + 1e-3));
    EXPECT_GE(points[3 * i + 1], 0.0);
    EXPECT_LT(points[3 * i + 1], sim_->box().b);
    // Lab frame: u_x = u'_x + gammadot y; the other components are the peculiar ones.
    EXPECT_NEAR(velocity[3 * i] - peculiar[3 * i], sim_->box().shear_rate * points[3 * i + 1], 1e-12);
    EXPECT_EQ(velocity[3 * i + 1], peculiar[3 * i + 1]);
    EXPECT_EQ(velocity[3 * i + 2], peculiar[3 * i + 2]);
  }
}

// Every pair (by id) whose centres are closer than the sum of radii in some image: all 3 x 5 x 3 images of j,
// the y images carrying the Lees-Edwards offset along x. Independent of the box's minimum-image code.
std::set<std::pair<int, int>> touching_pairs_by_brute_force(const Particles& p, const LeesEdwardsBox& box) {
  std::set<std::pair<int, int>> pairs;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      const double reach = p.radius[i] + p.radius[j];
      bool touching = false;
      for (int sy = -1; sy <= 1 && !touching; ++sy)
        for (int sx = -2; sx <= 2 && !touching; ++sx)
          for (int sz = -1; sz <= 1 && !touching; ++sz) {
            const double dx = p.x[i] - (p.x[j] + sy * box.offset + sx * box.a);
            const double dy = p.y[i] - (p.y[j] + sy * box.b);
            const double dz = p.z[i] - (p.z[j] + sz * box.c);
            touching = dx * dx + dy * dy + dz * dz < reach * reach;
          }
      if (touching) pairs.insert(std::minmax(static_cast<int>(p.id[i]), static_cast<int>(p.id[j])));
    }
  return pairs;
}

TEST_F(Snapshot, ContactFileHoldsExactlyTheTouchingPairsFoundByBruteForce) {
  const std::set<std::pair<int, int>> expected = touching_pairs_by_brute_force(sim_->particles(), sim_->box());
  ASSERT_GT(expected.size(), sim_->particles().size());  // a dense sheared scene: Z > 2
  const PolyData file = read_polydata(files_.contacts);
  ASSERT_EQ(file.attribute("NumberOfLines"), expected.size());
  EXPECT_EQ(file.attribute("NumberOfPoints"), 2 * expected.size());
  const std::vector<double> id_i = file.array("id_i"), id_j = file.array("id_j");
  ASSERT_EQ(id_i.size(), expected.size());
  ASSERT_EQ(id_j.size(), expected.size());
  std::set<std::pair<int, int>> written;
  for (std::size_t c = 0; c < id_i.size(); ++c)
    written.insert(std::minmax(static_cast<int>(id_i[c]), static_cast<int>(id_j[c])));
  EXPECT_EQ(written, expected);
  // Line c joins points 2c and 2c + 1.
  const std::vector<double> connectivity = file.array("connectivity"), offsets = file.array("offsets");
  ASSERT_EQ(connectivity.size(), 2 * expected.size());
  ASSERT_EQ(offsets.size(), expected.size());
  for (std::size_t k = 0; k < connectivity.size(); ++k) EXPECT_EQ(connectivity[k], static_cast<double>(k));
  for (std::size_t c = 0; c < offsets.size(); ++c) EXPECT_EQ(offsets[c], static_cast<double>(2 * (c + 1)));
}

TEST_F(Snapshot, EachContactOverlapsAndRunsFromParticleIToAnImageOfParticleJ) {
  const Particles& p = sim_->particles();
  const LeesEdwardsBox& box = sim_->box();
  std::vector<std::size_t> index_of_id(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) index_of_id[p.id[i]] = i;
  const PolyData file = read_polydata(files_.contacts);
  const std::vector<double> points = file.points(), overlap = file.array("overlap");
  const std::vector<double> id_i = file.array("id_i"), id_j = file.array("id_j");
  const std::vector<double> elastic = file.array("elastic_normal_force");
  ASSERT_EQ(points.size(), 6 * overlap.size());
  ASSERT_EQ(elastic.size(), overlap.size());
  ASSERT_EQ(id_i.size(), overlap.size());
  ASSERT_EQ(id_j.size(), overlap.size());
  int across_a_boundary = 0;
  for (std::size_t c = 0; c < overlap.size(); ++c) {
    const std::size_t i = index_of_id[static_cast<std::size_t>(id_i[c])];
    const std::size_t j = index_of_id[static_cast<std::size_t>(id_j[c])];
    const double* first = &points[6 * c];
    const double* second = &points[6 * c + 3];
    EXPECT_EQ(first[0], p.x[i]);
    EXPECT_EQ(first[1], p.y[i]);
    EXPECT_EQ(first[2], p.z[i]);
    // The second point is particle j shifted by a lattice vector of the sheared images.
    const double sy = std::round((second[1] - p.y[j]) / box.b);
    const double sx = (second[0] - p.x[j] - sy * box.offset) / box.a;
    const double sz = (second[2] - p.z[j]) / box.c;
    EXPECT_NEAR(second[1] - p.y[j], sy * box.b, 1e-12);
    EXPECT_NEAR(sx, std::round(sx), 1e-12);
    EXPECT_NEAR(sz, std::round(sz), 1e-12);
    across_a_boundary += sy != 0 || std::round(sx) != 0 || std::round(sz) != 0;
    const double length = std::hypot(first[0] - second[0], first[1] - second[1], first[2] - second[2]);
    EXPECT_GT(overlap[c], 0.0);
    EXPECT_NEAR(overlap[c], p.radius[i] + p.radius[j] - length, 1e-12);
    EXPECT_NEAR(elastic[c], sim_->constants().contact.kn * overlap[c], 1e-9 * elastic[c]);
  }
  EXPECT_GT(across_a_boundary, 0);  // a 5 D box has many; the image rule above was exercised
}

// Tangential forces are perpendicular to the branch vector, so the trace of the contact stress is
// sum F_n |r_ij| / V with the full normal force (spring plus dashpot) alone, whatever the friction; and P_n is
// sum K_n x_n^2 / 2 / V. Both come from the kernel's own measurement of the same state.
TEST_F(Snapshot, NormalForcesAddUpToTheKernelsContactStressAndElasticEnergy) {
  const PolyData file = read_polydata(files_.contacts);
  const std::vector<double> points = file.points(), force = file.array("normal_force");
  const std::vector<double> elastic = file.array("elastic_normal_force"), overlap = file.array("overlap");
  ASSERT_EQ(points.size(), 6 * force.size());
  ASSERT_EQ(overlap.size(), force.size());
  double trace = 0, elastic_trace = 0, normal_energy = 0, force_sum = 0;
  for (std::size_t c = 0; c < force.size(); ++c) {
    const double length = std::hypot(points[6 * c] - points[6 * c + 3], points[6 * c + 1] - points[6 * c + 4],
                                     points[6 * c + 2] - points[6 * c + 5]);
    trace += force[c] * length;
    elastic_trace += elastic[c] * length;
    normal_energy += 0.5 * sim_->constants().contact.kn * overlap[c] * overlap[c];
    force_sum += force[c];
  }
  const double volume = sim_->box().volume();
  const Sample kernel = sim_->measure();
  const double kernel_trace =
      kernel[Quantity::sigma_xx_contact] + kernel[Quantity::sigma_yy_contact] + kernel[Quantity::sigma_zz_contact];
  EXPECT_GT(force_sum, 0.0);
  EXPECT_NEAR(trace / volume, kernel_trace, 1e-9 * std::abs(kernel_trace));
  // The dashpot's share is resolved by that tolerance, so a wrong damping would be seen.
  EXPECT_GT(std::abs(trace - elastic_trace) / volume, 1e-6 * std::abs(kernel_trace));
  EXPECT_NEAR(normal_energy / volume, kernel[Quantity::P_n], 1e-9 * kernel[Quantity::P_n]);
  EXPECT_NEAR(static_cast<double>(force.size()), kernel[Quantity::coordination] * sim_->particles().size() / 2,
              1e-6);
}

TEST_F(Snapshot, ForceNetworkPictureIsANonEmptyPng) {
  if (!find_matplotlib_python()) GTEST_SKIP() << "no python3 with matplotlib";
  SnapshotFiles files = files_;
  draw_force_network(files, (*dir_ / "small_0_force_network.png").string());
  ASSERT_FALSE(files.force_network_png.empty()) << files.png_note;
  std::ifstream in(files.force_network_png, std::ios::binary);
  ASSERT_TRUE(in);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_GT(bytes.size(), 1000u);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
}

// VTK's own reader (what ParaView uses), when this machine has its Python bindings (Debian: python3-vtk9).
TEST_F(Snapshot, VtkReaderReadsBothFilesWithTheirCountsAndArrays) {
  if (std::system(SHEARSTUDY_PYTHON " -c 'import vtkmodules.vtkIOXML' > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "no VTK Python bindings in " SHEARSTUDY_PYTHON " (Debian: python3-vtk9)";
  const std::filesystem::path script = *dir_ / "read_with_vtk.py";
  std::ofstream(script) << R"(import sys
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader
def read(path):
    reader = vtkXMLPolyDataReader()
    reader.SetFileName(path)
    reader.Update()
    return reader.GetOutput()
particles, contacts = read(sys.argv[1]), read(sys.argv[2])
n, lines = int(sys.argv[3]), int(sys.argv[4])
ok = (particles.GetNumberOfPoints() == n and particles.GetNumberOfVerts() == n and
      contacts.GetNumberOfPoints() == 2 * lines and contacts.GetNumberOfLines() == lines and
      all(particles.GetPointData().GetArray(a) is not None for a in
          ("diameter", "velocity", "peculiar_velocity", "spin", "id")) and
      particles.GetPointData().GetArray("velocity").GetNumberOfComponents() == 3 and
      all(contacts.GetCellData().GetArray(a) is not None and
          contacts.GetCellData().GetArray(a).GetNumberOfTuples() == lines
          for a in ("normal_force", "elastic_normal_force", "overlap")))
sys.exit(0 if ok else 1)
)";
  const std::size_t lines = read_polydata(files_.contacts).array("overlap").size();
  ASSERT_GT(lines, 0u);
  const std::string command = SHEARSTUDY_PYTHON " '" + script.string() + "' '" + files_.particles + "' '" +
                              files_.contacts + "' " + std::to_string(sim_->particles().size()) + " " +
                              std::to_string(lines) + " 2>&1";
  EXPECT_EQ(std::system(command.c_str()), 0) << command;
}

TEST(SnapshotCommand, WritesEachSnapshotAtItsStrain) {
  const testing_support::TemporaryDirectory dir("snapshot_command");
  SnapshotOptions options;
  options.scene.box = {5.0, 5.0, 5.0};
  options.strain = 0.1;
  options.count = 2;
  options.every = 0.2;
  options.png = false;
  options.out_prefix = (dir / "run").string();
  ASSERT_EQ(snapshot_command(options), 0);
  const double half_step = 0.5 * SceneConstants::of(options.scene).contact.dt;
  for (int k = 0; k < 2; ++k) {
    const SnapshotFiles files = snapshot_paths(options.out_prefix, k);
    EXPECT_FALSE(std::filesystem::exists(files.force_network_png));
    for (const std::string& path : {files.particles, files.contacts}) {
      ASSERT_TRUE(std::filesystem::exists(path)) << path;
      const std::vector<double> strain = read_polydata(path).array("strain");
      ASSERT_EQ(strain.size(), 1u);
      EXPECT_NEAR(strain[0], options.strain + k * options.every, half_step + 1e-12);
    }
  }
  EXPECT_FALSE(std::filesystem::exists(snapshot_paths(options.out_prefix, 2).particles));
}

TEST(SnapshotCommand, RejectsBadOptionsWithStatus2) {
  SnapshotOptions options;
  options.count = 0;
  EXPECT_EQ(snapshot_command(options), 2);
  options.count = 2;
  options.every = 0;
  EXPECT_EQ(snapshot_command(options), 2);
  options.count = 1;
  options.strain = -1;
  EXPECT_EQ(snapshot_command(options), 2);
}

// ---- `shearstudy snapshot --out`: our files only, through the binary ----

using testing_support::changes;
using testing_support::directory_state;
using testing_support::lines_of;
using testing_support::ProcessResult;
using testing_support::read_file;
using testing_support::write_file;

class SnapshotOutput : public testing::Test {
 protected:
  // A quick snapshot (a box of 4 diameters, strain 0.05) with the file prefix "snap" in the test's directory.
  ProcessResult snapshot(bool png = false) const {
    std::vector<std::string> args{"snapshot", "--box", "4", "--strain", "0.05", "--out", "snap"};
    if (!png) args.push_back("--no-png");
    return testing_support::run_binary(args, work_);
  }
  std::filesystem::path at(const std::string& name) const { return work_ / name; }
  static ino_t inode(const std::filesystem::path& path) {
    struct stat info {};
    return ::lstat(path.c_str(), &info) == 0 ? info.st_ino : 0;
  }
  // A refusal: status 2, nothing on stdout, one line naming `path` and `why`, the directory as it was.
  void expect_refused(const std::string& path, const std::string& why, bool png = false) const {
    const auto before = directory_state(work_);
    const ProcessResult refused = snapshot(png);
    EXPECT_EQ(refused.status, 2) << refused.err;
    EXPECT_EQ(refused.out, "");
    ASSERT_EQ(lines_of(refused.err).size(), 1u) << refused.err;
    EXPECT_NE(refused.err.find(path), std::string::npos) << refused.err;
    EXPECT_NE(refused.err.find(why), std::string::npos) << refused.err;
    EXPECT_NE(refused.err.find("--out"), std::string::npos) << refused.err;
    EXPECT_EQ(changes(before, directory_state(work_)), std::vector<std::string>{});
  }

  testing_support::TemporaryDirectory dir_{"snapshot_output"};
  std::filesystem::path work_ = dir_.fresh("work");  // the binary's stdout and stderr go beside it, in dir_
};

TEST_F(SnapshotOutput, EachVtpFileStartsWithTheMark) {
  ASSERT_EQ(snapshot().status, 0);
  for (const char* name : {"snap_0_particles.vtp", "snap_0_contacts.vtp"}) {
    const std::vector<std::string> lines = lines_of(read_file(at(name)));
    ASSERT_GE(lines.size(), 3u) << name;
    EXPECT_EQ(lines[0], "<?xml version=\"1.0\"?>") << name;
    EXPECT_EQ(lines[1], "<!-- written by shearstudy snapshot -->") << name;
    EXPECT_TRUE(lines[2].starts_with("<!-- shearstudy ")) << name;  // what the file holds, as before
  }
}

TEST_F(SnapshotOutput, ItsOwnEarlierFilesAreReplacedLeavingNoTemporaryBehind) {
  ASSERT_EQ(snapshot().status, 0);
  const std::string particles = read_file(at("snap_0_particles.vtp"));
  const ino_t first = inode(at("snap_0_particles.vtp"));
  const ProcessResult again = snapshot();
  ASSERT_EQ(again.status, 0) << again.err;
  EXPECT_NE(inode(at("snap_0_particles.vtp")), first) << "a new file, renamed into place";
  EXPECT_EQ(read_file(at("snap_0_particles.vtp")), particles) << "the same scene, the same bytes";
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(work_)) names.push_back(entry.path().filename());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"snap_0_contacts.vtp", "snap_0_particles.vtp"}));
}

TEST_F(SnapshotOutput, ForeignFileIsRefusedAndLeftUnchanged) {
  write_file(at("snap_0_contacts.vtp"), "my notes, not a snapshot\n");
  expect_refused("snap_0_contacts.vtp", "not written by shearstudy snapshot");
  EXPECT_FALSE(std::filesystem::exists(at("snap_0_particles.vtp"))) << "nothing is written, not even the other file";
}

TEST_F(SnapshotOutput, VtkFileWithoutTheMarkIsRefused) {
  ASSERT_EQ(snapshot().status, 0);
  std::string text = read_file(at("snap_0_particles.vtp"));
  const std::string mark = "<!-- written by shearstudy snapshot -->\n";
  text.erase(text.find(mark), mark.size());  // a VTK file as ParaView or an older shearstudy writes it
  write_file(at("snap_0_particles.vtp"), text);
  expect_refused("snap_0_particles.vtp", "not written by shearstudy snapshot");
}

TEST_F(SnapshotOutput, SymbolicLinkIsRefusedAndItsTargetLeftUnchanged) {
  write_file(at("victim.txt"), "precious\n");
  std::filesystem::create_symlink("victim.txt", at("snap_0_particles.vtp"));
  expect_refused("snap_0_particles.vtp", "symbolic link");
  EXPECT_EQ(read_file(at("victim.txt")), "precious\n");
  std::filesystem::remove(at("snap_0_particles.vtp"));
  std::filesystem::create_symlink("missing.vtp", at("snap_0_contacts.vtp"));  // a dangling link is a link too
  expect_refused("snap_0_contacts.vtp", "symbolic link");
  EXPECT_FALSE(std::filesystem::exists(at("missing.vtp")));
}

TEST_F(SnapshotOutput, DirectoryOrFifoIsRefusedWithoutAHang) {
  std::filesystem::create_directory(at("snap_0_particles.vtp"));
  expect_refused("snap_0_particles.vtp", "directory");
  std::filesystem::remove(at("snap_0_particles.vtp"));
  ASSERT_EQ(::mkfifo(at("snap_0_contacts.vtp").c_str(), 0644), 0);
  expect_refused("snap_0_contacts.vtp", "not a regular file");
}

TEST_F(SnapshotOutput, ForceNetworkPngIsReplacedOnlyIfASnapshotDrewIt) {
  if (!find_matplotlib_python()) GTEST_SKIP() << "no python3 with matplotlib";
  ASSERT_EQ(snapshot(true).status, 0);
  const std::filesystem::path png = at("snap_0_force_network.png");
  ASSERT_TRUE(std::filesystem::exists(png));
  EXPECT_NE(read_file(png).find("shearstudy snapshot (tools/force_network.py)"), std::string::npos)
      << "the PNG carries the mark";
  const ino_t first = inode(png);
  const ProcessResult again = snapshot(true);
  ASSERT_EQ(again.status, 0) << again.err;
  EXPECT_NE(inode(png), first);
  // A PNG of someone else's: our picture with its mark changed.
  std::string foreign = read_file(png);
  foreign.replace(foreign.find("shearstudy snapshot"), 19, "holiday photo album");
  write_file(png, foreign);
  expect_refused("snap_0_force_network.png", "not written by shearstudy snapshot", true);
}

}  // namespace
}  // namespace shearstudy
