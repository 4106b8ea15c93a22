// Snapshots of a sheared scene: the contact network recomputed from the particle state, the call of
// tools/force_network.py for the PNG, and the command. See snapshot.h; the VTK files are vtk_writer.cpp's, the
// marks, replacement and process spawning snapshot_files.cpp's.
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

#include "engine/cli/snapshot_files.h"
#include "engine/run/exit_status.h"

#include "engine/store/store.h"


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

using snapshot_files::cached_matplotlib_python;
using snapshot_files::replace_with;
using snapshot_files::run_process;
using snapshot_files::temporary_beside;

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
    return exit_status::usage;
  };
  if (!std::isfinite(o.strain) || o.strain < 0) return bad("--strain must be a finite number >= 0");
  if (o.count < 1) return bad("--count must be at least 1");
  if (o.count > 1 && !(std::isfinite(o.every) && o.every > 0)) return bad("--every must be > 0 when --count > 1");
  if (o.out_prefix.empty()) return bad("--out prefix must not be empty");
  // The rule of --db: a name that prints on one line, in a directory that exists.
  if (const std::string problem = path_name_problem(o.out_prefix); !problem.empty())
    return bad(fmt::format("--out: the prefix {}: name files whose names print on one line", problem));
  if (const std::string problem = missing_directory_problem(o.out_prefix); !problem.empty())
    return bad(fmt::format("--out: {}: snapshot makes no directories", problem));
  // Two snapshots on one time step would be the same state written twice (at --every 1e-300, 10,000 times).
  const double step_strain = SceneConstants::of(o.scene).contact.dt;  // gammadot = 1 in kernel units
  auto step_of = [&](int k) { return std::llround((o.strain + k * o.every) / step_strain); };
  for (int k = 1; k < o.count; ++k)
    if (step_of(k) <= step_of(k - 1))
      return bad(fmt::format("--every: snapshots {} and {} would fall on the same time step (strain {:.6g}): at most "
                             "one snapshot per time step; --every must be at least the strain of one step, {:.3g}",
                             k - 1, k, o.strain + (k - 1) * o.every, step_strain));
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
    return exit_status::failures;
  }
  return exit_status::ok;
}

}  // namespace shearstudy
