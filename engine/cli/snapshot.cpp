// Snapshots of a sheared scene: the contact network recomputed from the particle state, VTK XML PolyData
// writers (ASCII, every double in its shortest round-trip form), the call of tools/force_network.py for the
// PNG, and the rule that an output replaces only a file an earlier snapshot wrote. See snapshot.h.
#include "engine/cli/snapshot.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <iterator>
#include <stdexcept>
#include <string_view>

#include <fmt/format.h>

extern char** environ;

#ifndef SHEARSTUDY_SOURCE_DIR
#error "SHEARSTUDY_SOURCE_DIR must name the source tree (CMake defines it; by hand: -DSHEARSTUDY_SOURCE_DIR=\"/work/main\")"
#endif

namespace shearstudy {

std::vector<NetworkContact> contact_network(const Simulation& sim) {
  const Particles& p = sim.particles();
  const NeighborList& list = sim.neighbors();
  const LeesEdwardsBox& box = sim.box();
  const ContactConstants& k = sim.constants().contact;
  const double gd = box.shear_rate;
  std::vector<NetworkContact> contacts;
  // The Verlet list holds every pair within reach at the end of a step (the step rebuilds it before the force
  // evaluation when it could miss one), so walking it finds every touching pair.
  for (std::size_t pair = 0; pair < list.size(); ++pair) {
    const std::uint32_t i = list.first[pair], j = list.second[pair];
    double rx = p.x[i] - p.x[j], ry = p.y[i] - p.y[j], rz = p.z[i] - p.z[j];
    box.minimum_image(rx, ry, rz);
    const double r2 = rx * rx + ry * ry + rz * rz;
    const double contact_distance = p.radius[i] + p.radius[j];
    if (!(r2 < contact_distance * contact_distance)) continue;  // the kernel's touching test
    const double distance = std::sqrt(r2);
    const double nx = rx / distance, ny = ry / distance, nz = rz / distance;
    NetworkContact c;
    c.i = i;
    c.j = j;
    c.rx = rx;
    c.ry = ry;
    c.rz = rz;
    c.overlap = contact_distance - distance;
    // The kernel's normal law (sim/contact_law.h) at the full-step velocities; v_n is the normal part of the
    // lab-frame relative velocity, whose mean-flow part is gammadot r_y along x.
    const double vn = (p.ux[i] - p.ux[j] + gd * ry) * nx + (p.uy[i] - p.uy[j]) * ny + (p.uz[i] - p.uz[j]) * nz;
    const NormalForce f = normal_force<true>(k, c.overlap, dashpot_coefficient(k, p.mass[i], p.mass[j]), vn);
    c.elastic_normal_force = f.elastic;
    c.normal_force = f.total;
    contacts.push_back(c);
  }
  return contacts;
}

SnapshotFiles snapshot_paths(const std::string& prefix, int k) {
  SnapshotFiles files;
  files.particles = fmt::format("{}_{}_particles.vtp", prefix, k);
  files.contacts = fmt::format("{}_{}_contacts.vtp", prefix, k);
  files.force_network_png = fmt::format("{}_{}_force_network.png", prefix, k);
  return files;
}

namespace {

// The mark of a file snapshot wrote: the start of each .vtp file (its second line), and the Software text of
// the force-network PNG (tools/force_network.py writes it). An existing output is replaced only when it has it.
constexpr std::string_view kVtpStart = "<?xml version=\"1.0\"?>\n<!-- written by shearstudy snapshot -->\n";
constexpr std::string_view kPngSoftware = "shearstudy snapshot (tools/force_network.py)";

// Up to `size` bytes from the start of the regular file at `path`, opened without following a link or
// blocking on a FIFO; nothing when it cannot be read as such.
std::optional<std::string> first_bytes(const std::string& path, std::size_t size) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return std::nullopt;
  struct stat info {};
  std::optional<std::string> bytes;
  if (::fstat(fd, &info) == 0 && S_ISREG(info.st_mode)) {
    bytes.emplace(size, '\0');
    std::size_t done = 0;
    while (done < size) {
      const ssize_t n = ::read(fd, bytes->data() + done, size - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;
      done += static_cast<std::size_t>(n);
    }
    bytes->resize(done);
  }
  ::close(fd);
  return bytes;
}

std::uint32_t big_endian_32(std::string_view bytes, std::size_t at) {
  std::uint32_t value = 0;
  for (std::size_t k = 0; k < 4; ++k) value = (value << 8) | static_cast<unsigned char>(bytes[at + k]);
  return value;
}

// Whether a PNG's tEXt chunks before its image data hold "Software" = kPngSoftware. Chunks: a 4-byte length,
// a 4-byte type, the data and a 4-byte CRC (PNG specification, section 5.3).
bool png_has_mark(std::string_view png) {
  constexpr std::string_view signature = "\x89PNG\r\n\x1a\n";
  if (!png.starts_with(signature)) return false;
  const std::string text = fmt::format("Software{}{}", '\0', kPngSoftware);
  for (std::size_t at = signature.size(); at + 8 <= png.size();) {
    const std::size_t length = big_endian_32(png, at);
    const std::string_view type = png.substr(at + 4, 4);
    if (type == "IDAT" || length > png.size() - at - 8) return false;
    if (type == "tEXt" && png.substr(at + 8, length) == text) return true;
    at += 12 + length;
  }
  return false;
}

using Buffer = fmt::memory_buffer;

template <class... Args>
void put(Buffer& out, fmt::format_string<Args...> format, Args&&... args) {
  fmt::format_to(std::back_inserter(out), format, std::forward<Args>(args)...);
}

// One ASCII DataArray; get(t, c) gives component c of tuple t. "{}" writes a double's shortest round-trip form.
template <class Get>
void data_array(Buffer& out, const char* type, const char* name, std::size_t tuples, int components, Get get,
                const char* extra = "") {
  put(out, "        <DataArray type=\"{}\"", type);
  if (*name) put(out, " Name=\"{}\"", name);
  if (components != 1) put(out, " NumberOfComponents=\"{}\"", components);
  put(out, "{} format=\"ascii\">\n", extra);
  for (std::size_t t = 0; t < tuples; ++t) {
    put(out, "         ");
    for (int c = 0; c < components; ++c) put(out, " {}", get(t, c));
    put(out, "\n");
  }
  put(out, "        </DataArray>\n");
}

void file_header(Buffer& out, const Simulation& sim, const char* comment) {
  const LeesEdwardsBox& box = sim.box();
  put(out, "{}", kVtpStart);
  put(out, "<!-- {} -->\n", comment);
  put(out, "<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n");
  put(out, "  <PolyData>\n");
  // The scene's geometry, so that a reader can redraw periodic images without the study file.
  put(out, "    <FieldData>\n");
  const double sides[3] = {box.a, box.b, box.c};
  data_array(out, "Float64", "box", 1, 3, [&](std::size_t, int c) { return sides[c]; }, " NumberOfTuples=\"1\"");
  data_array(out, "Float64", "lees_edwards_offset", 1, 1, [&](std::size_t, int) { return box.offset; },
             " NumberOfTuples=\"1\"");
  data_array(out, "Float64", "shear_rate", 1, 1, [&](std::size_t, int) { return box.shear_rate; },
             " NumberOfTuples=\"1\"");
  data_array(out, "Float64", "strain", 1, 1, [&](std::size_t, int) { return sim.strain(); },
             " NumberOfTuples=\"1\"");
  put(out, "    </FieldData>\n");
}

void file_footer(Buffer& out) {
  put(out, "  </PolyData>\n");
  put(out, "</VTKFile>\n");
}

// `count` cells of `per_cell` consecutive points each: connectivity 0 1 2 ..., offsets per_cell, 2 per_cell, ....
// VTK reads connectivity as a one-component array, whatever the cell size; one cell is written per text row.
void cells(Buffer& out, const char* tag, std::size_t count, std::size_t per_cell) {
  put(out, "      <{}>\n", tag);
  put(out, "        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
  for (std::size_t t = 0; t < count; ++t) {
    put(out, "         ");
    for (std::size_t c = 0; c < per_cell; ++c) put(out, " {}", t * per_cell + c);
    put(out, "\n");
  }
  put(out, "        </DataArray>\n");
  data_array(out, "Int64", "offsets", count, 1, [&](std::size_t t, int) { return (t + 1) * per_cell; });
  put(out, "      </{}>\n", tag);
}

// A new empty file beside `path` (in its directory, so that rename() replaces `path` in one step), made with
// O_EXCL so that no name that exists is opened; its name ends in `suffix`. The directory is made if missing.
std::string temporary_beside(const std::string& path, const std::string& suffix, int& fd) {
  const std::filesystem::path target(path);
  const std::filesystem::path directory = target.parent_path().empty() ? "." : target.parent_path();
  std::error_code ignored;
  std::filesystem::create_directories(directory, ignored);
  std::string name = (directory / fmt::format(".{}.XXXXXX{}", target.filename().string(), suffix)).string();
  fd = ::mkstemps(name.data(), static_cast<int>(suffix.size()));
  if (fd < 0) throw std::runtime_error(fmt::format("cannot write {}: {}", path, std::strerror(errno)));
  ::fchmod(fd, 0644);
  return name;
}

// Renames the finished `temporary` to `path` if snapshot may replace what is there now, else removes it and
// throws the reason. rename() replaces a name; it never writes through a link at it.
void replace_with(const std::string& temporary, const std::string& path) {
  std::string problem = snapshot_output_problem(path);
  if (problem.empty() && ::rename(temporary.c_str(), path.c_str()) != 0)
    problem = fmt::format("cannot write {}: {}", path, std::strerror(errno));
  if (problem.empty()) return;
  ::unlink(temporary.c_str());
  throw std::runtime_error(problem);
}

void write_file(const std::string& path, const Buffer& out) {
  int fd = -1;
  const std::string temporary = temporary_beside(path, "", fd);
  bool written = true;
  for (std::size_t done = 0; written && done < out.size();) {
    const ssize_t n = ::write(fd, out.data() + done, out.size() - done);
    if (n < 0 && errno == EINTR) continue;
    written = n > 0;
    if (written) done += static_cast<std::size_t>(n);
  }
  int error = written ? 0 : (errno != 0 ? errno : EIO);
  if (::close(fd) != 0 && error == 0) error = errno;
  if (error != 0) {
    ::unlink(temporary.c_str());
    throw std::runtime_error(fmt::format("cannot write {}: {}", path, std::strerror(error)));
  }
  replace_with(temporary, path);
}

// Runs argv without a shell and waits; -1 when it could not be started or did not exit normally.
int run_process(const std::vector<std::string>& argv, bool quiet) {
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (quiet) {
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  }
  std::fflush(nullptr);
  std::cout.flush();
  pid_t pid = 0;
  const int spawned = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) return -1;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

const std::optional<std::string>& cached_matplotlib_python() {
  static const std::optional<std::string> python = find_matplotlib_python();
  return python;
}

}  // namespace

void write_particles_vtp(const Simulation& sim, const std::string& path) {
  const Particles& p = sim.particles();
  const double gd = sim.box().shear_rate;
  const std::size_t n = p.size();
  Buffer out;
  file_header(out, sim,
              "shearstudy particle snapshot, kernel units (D = rho = gammadot = 1). velocity is the lab-frame "
              "velocity u' + gammadot y x_hat with y in [0, b) (the bottom of the box at rest); "
              "peculiar_velocity is u'; spin the absolute angular velocity; id the particle's index when the scene "
              "was built.");
  put(out, "    <Piece NumberOfPoints=\"{}\" NumberOfVerts=\"{}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" "
           "NumberOfPolys=\"0\">\n", n, n);
  put(out, "      <PointData Scalars=\"diameter\" Vectors=\"velocity\">\n");
  data_array(out, "Float64", "diameter", n, 1, [&](std::size_t i, int) { return 2.0 * p.radius[i]; });
  data_array(out, "Float64", "velocity", n, 3, [&](std::size_t i, int c) {
    return c == 0 ? p.ux[i] + gd * p.y[i] : c == 1 ? p.uy[i] : p.uz[i];
  });
  data_array(out, "Float64", "peculiar_velocity", n, 3,
             [&](std::size_t i, int c) { return c == 0 ? p.ux[i] : c == 1 ? p.uy[i] : p.uz[i]; });
  data_array(out, "Float64", "spin", n, 3,
             [&](std::size_t i, int c) { return c == 0 ? p.wx[i] : c == 1 ? p.wy[i] : p.wz[i]; });
  data_array(out, "UInt32", "id", n, 1, [&](std::size_t i, int) { return p.id[i]; });
  put(out, "      </PointData>\n");
  put(out, "      <Points>\n");
  data_array(out, "Float64", "", n, 3,
             [&](std::size_t i, int c) { return c == 0 ? p.x[i] : c == 1 ? p.y[i] : p.z[i]; });
  put(out, "      </Points>\n");
  cells(out, "Verts", n, 1);
  put(out, "    </Piece>\n");
  file_footer(out);
  write_file(path, out);
}

void write_contacts_vtp(const Simulation& sim, const std::vector<NetworkContact>& contacts,
                        const std::string& path) {
  const Particles& p = sim.particles();
  const std::size_t n = contacts.size();
  Buffer out;
  file_header(out, sim,
              "shearstudy contact network, kernel units (D = rho = gammadot = 1). One line per touching pair, from "
              "the centre of particle i to the minimum image of particle j (r_i - r_ij): for a pair across the "
              "Lees-Edwards or a periodic boundary the second point lies outside the box. normal_force is "
              "K_n x_n - C_n v_n (elastic spring plus dashpot, negative near the end of a contact), "
              "elastic_normal_force K_n x_n, overlap x_n; id_i and id_j are the particle ids.");
  put(out, "    <Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" "
           "NumberOfPolys=\"0\">\n", 2 * n, n);
  put(out, "      <CellData Scalars=\"normal_force\">\n");
  data_array(out, "Float64", "normal_force", n, 1, [&](std::size_t c, int) { return contacts[c].normal_force; });
  data_array(out, "Float64", "elastic_normal_force", n, 1,
             [&](std::size_t c, int) { return contacts[c].elastic_normal_force; });
  data_array(out, "Float64", "overlap", n, 1, [&](std::size_t c, int) { return contacts[c].overlap; });
  data_array(out, "UInt32", "id_i", n, 1, [&](std::size_t c, int) { return p.id[contacts[c].i]; });
  data_array(out, "UInt32", "id_j", n, 1, [&](std::size_t c, int) { return p.id[contacts[c].j]; });
  put(out, "      </CellData>\n");
  put(out, "      <Points>\n");
  data_array(out, "Float64", "", 2 * n, 3, [&](std::size_t t, int axis) {
    const NetworkContact& c = contacts[t / 2];
    const double centre = axis == 0 ? p.x[c.i] : axis == 1 ? p.y[c.i] : p.z[c.i];
    const double branch = axis == 0 ? c.rx : axis == 1 ? c.ry : c.rz;
    return t % 2 == 0 ? centre : centre - branch;
  });
  put(out, "      </Points>\n");
  cells(out, "Lines", n, 2);
  put(out, "    </Piece>\n");
  file_footer(out);
  write_file(path, out);
}

std::string snapshot_output_problem(const std::string& path) {
  struct stat info {};
  if (::lstat(path.c_str(), &info) != 0) {
    if (errno == ENOENT) return {};
    return fmt::format("--out: {}: {}", path, std::strerror(errno));
  }
  if (S_ISLNK(info.st_mode))
    return fmt::format("--out: {} is a symbolic link: snapshot writes only to a plain path, never through a link",
                       path);
  if (S_ISDIR(info.st_mode)) return fmt::format("--out: {} is a directory: name a file prefix", path);
  if (!S_ISREG(info.st_mode)) return fmt::format("--out: {} is not a regular file (a FIFO or a device)", path);
  const bool png = std::filesystem::path(path).extension() == ".png";
  const std::optional<std::string> start = first_bytes(path, png ? 64 * 1024 : kVtpStart.size());
  if (start && (png ? png_has_mark(*start) : *start == kVtpStart)) return {};
  return fmt::format("--out: {} exists and was not written by shearstudy snapshot (no \"{}\" mark): snapshot "
                     "replaces only its own files; move it away or choose another --out",
                     path, png ? "Software: " + std::string(kPngSoftware) : "written by shearstudy snapshot");
}

std::optional<std::string> find_matplotlib_python() {
  // The first python3 on PATH may be one (pyenv, a virtualenv) without matplotlib; Debian's has it when
  // python3-matplotlib is installed.
  for (const char* candidate : {"python3", "/usr/bin/python3"})
    if (run_process({candidate, "-c", "import matplotlib"}, true) == 0) return std::string(candidate);
  return std::nullopt;
}

std::string force_network_script() { return SHEARSTUDY_SOURCE_DIR "/tools/force_network.py"; }

void draw_force_network(SnapshotFiles& files, const std::string& png_path) {
  files.force_network_png.clear();
  const std::optional<std::string>& python = cached_matplotlib_python();
  if (!python) {
    files.png_note = "no force-network PNG: neither python3 nor /usr/bin/python3 imports matplotlib "
                     "(Debian: apt-get install python3-matplotlib); the .vtp files are written";
    return;
  }
  // The script draws into a new file of ours beside png_path; only then is png_path replaced.
  int fd = -1;
  const std::string temporary = temporary_beside(png_path, ".png", fd);
  ::close(fd);
  const int status = run_process({*python, force_network_script(), "--contacts", files.contacts, "--particles",
                                  files.particles, "--out", temporary},
                                 false);
  if (status != 0) {
    ::unlink(temporary.c_str());
    throw std::runtime_error(fmt::format("{} {} failed (exit status {}) drawing {}", *python,
                                         force_network_script(), status, png_path));
  }
  replace_with(temporary, png_path);
  files.force_network_png = png_path;
}

SnapshotFiles write_snapshot(const Simulation& sim, const std::string& prefix, int k, bool png) {
  SnapshotFiles files = snapshot_paths(prefix, k);
  const std::string png_path = files.force_network_png;
  files.force_network_png.clear();
  write_particles_vtp(sim, files.particles);
  write_contacts_vtp(sim, contact_network(sim), files.contacts);
  if (png) draw_force_network(files, png_path);
  return files;
}

int snapshot_command(const SnapshotOptions& o) {
  auto bad = [](const std::string& why) {
    std::fprintf(stderr, "shearstudy snapshot: %s\n", why.c_str());
    return 2;
  };
  if (!std::isfinite(o.strain) || o.strain < 0) return bad("--strain must be a finite number >= 0");
  if (o.count < 1) return bad("--count must be at least 1");
  if (o.count > 1 && !(std::isfinite(o.every) && o.every > 0)) return bad("--every must be > 0 when --count > 1");
  if (o.out_prefix.empty()) return bad("--out prefix must not be empty");
  // Every file it would write, checked before anything is: snapshot replaces only files it wrote itself.
  std::vector<std::string> problems;
  for (int k = 0; k < o.count; ++k) {
    const SnapshotFiles files = snapshot_paths(o.out_prefix, k);
    std::vector<std::string> paths{files.particles, files.contacts};
    if (o.png) paths.push_back(files.force_network_png);
    for (const std::string& path : paths)
      if (std::string problem = snapshot_output_problem(path); !problem.empty()) problems.push_back(std::move(problem));
  }
  if (!problems.empty())
    return bad(problems.size() == 1 ? problems[0]
                                    : fmt::format("{} (and {} more)", problems[0], problems.size() - 1));
  try {
    Simulation sim(o.scene);
    fmt::print("shearstudy snapshot: C = {}, K* = {:g}, e = {}, mu = {}, box {} x {} x {} D, seed {}: N = {}\n",
               o.scene.volume_fraction, o.scene.kstar, o.scene.restitution, o.scene.friction, o.scene.box[0],
               o.scene.box[1], o.scene.box[2], o.scene.seed, sim.particles().size());
    bool noted = false;
    for (int k = 0; k < o.count; ++k) {
      const double target = o.strain + k * o.every;
      const std::int64_t steps = std::llround(target / (sim.dt() * sim.box().shear_rate)) - sim.steps();
      if (steps > 0) sim.advance(steps);
      const Particles& p = sim.particles();
      for (std::size_t i = 0; i < p.size(); ++i)
        if (!std::isfinite(p.x[i] + p.y[i] + p.z[i] + p.ux[i] + p.uy[i] + p.uz[i]))
          throw std::runtime_error(fmt::format("the simulation became unstable before strain {}", target));
      // The .vtp files are listed before the PNG is drawn, so a failing plot still shows what was written.
      SnapshotFiles files = write_snapshot(sim, o.out_prefix, k, false);
      fmt::print("snapshot {} at strain {:.4f}:\n  {}\n  {}\n", k, sim.strain(), files.particles, files.contacts);
      std::fflush(stdout);
      if (!o.png) continue;
      draw_force_network(files, snapshot_paths(o.out_prefix, k).force_network_png);
      if (!files.force_network_png.empty()) fmt::print("  {}\n", files.force_network_png);
      std::fflush(stdout);
      if (!files.png_note.empty() && !noted) {
        std::fprintf(stderr, "shearstudy snapshot: %s\n", files.png_note.c_str());
        noted = true;
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "shearstudy snapshot: %s\n", e.what());
    return 1;
  }
  return 0;
}

}  // namespace shearstudy
