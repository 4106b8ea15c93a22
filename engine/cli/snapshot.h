// Particle and contact-network snapshots of a sheared scene (the paper's Fig. 2, force chains): VTK XML PolyData
// files that ParaView opens, and a PNG of the strong-force network projected on the x-y plane, drawn by
// tools/force_network.py. `shearstudy snapshot` is snapshot_command; the pieces are public for tests and for a
// study that wants snapshots of its own runs.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "sim/scene.h"
#include "sim/simulation.h"

namespace shearstudy {

struct SnapshotOptions {
  SceneParams scene;
  double strain = 20;                    // strain of the first snapshot
  std::string out_prefix = "snapshot";   // files are <prefix>_<k>_particles.vtp, ..._contacts.vtp, ..._force_network.png
  int count = 1;                         // number of snapshots, k = 0 .. count - 1
  double every = 0.5;                    // strain between snapshots when count > 1
  bool png = true;                       // also draw the force network (needs python3 with matplotlib)
};

// Builds Simulation(scene), shears it to options.strain (then on by options.every for each further snapshot)
// and writes the snapshots, printing each file written. Exit status: 0 (also when the PNG was asked for but no
// python with matplotlib was found: the .vtp files are written and a message says so), 1 when the scene cannot
// be packed, a file cannot be written or the plotting script fails, 2 for bad options and for an output it may
// not replace (snapshot_output_problem), checked for every file before anything is written.
int snapshot_command(const SnapshotOptions& options);

// One contact of the network, recomputed from the particle state with the kernel's contact law (sim/contact.h).
struct NetworkContact {
  std::uint32_t i = 0, j = 0;        // indices into Simulation::particles(), as listed by the neighbour list
  double rx = 0, ry = 0, rz = 0;     // branch vector r_i - r_j, minimum image (Lees-Edwards shift included)
  double overlap = 0;                // x_n = r_i + r_j - |r_ij| > 0
  double elastic_normal_force = 0;   // K_n x_n
  double normal_force = 0;           // K_n x_n - C_n v_n, C_n = 2 zeta sqrt(m_eff K_n); may be < 0 (dashpot)
};

// Every touching pair of the current state, in neighbour-list order. The normal relative velocity v_n uses the
// current velocities (u'_i - u'_j + gammadot r_y x_hat) as Simulation::measure() does, so the forces are the
// ones a measurement of this state sees, not the predicted-velocity ones of the last step.
std::vector<NetworkContact> contact_network(const Simulation& sim);

// The files of one snapshot; force_network_png is empty when no PNG was made, and png_note then says why.
struct SnapshotFiles {
  std::string particles;
  std::string contacts;
  std::string force_network_png;
  std::string png_note;
};

// Paths of snapshot k: <prefix>_<k>_particles.vtp and so on.
SnapshotFiles snapshot_paths(const std::string& prefix, int k);

// Why snapshot may not write the output `path`, or "" if it may. It never writes over a file it did not write:
// an existing file is replaced only if it carries snapshot's mark (a .vtp file whose second line is
// "<!-- written by shearstudy snapshot -->", a PNG whose Software text is "shearstudy snapshot
// (tools/force_network.py)"), never a symbolic link (nor its target), a directory, a FIFO or a device. Every
// file is written to a new file beside it and renamed into place after this check.
std::string snapshot_output_problem(const std::string& path);

// Particles as vertices with point data diameter, velocity (lab frame, u' + gammadot y x_hat), peculiar_velocity,
// spin and id; field data box (a, b, c), lees_edwards_offset and strain. Throws std::runtime_error on I/O errors
// and when `path` may not be replaced (snapshot_output_problem).
void write_particles_vtp(const Simulation& sim, const std::string& path);
// Contacts as lines from particle i to the minimum image of j, with cell data normal_force,
// elastic_normal_force, overlap, id_i and id_j, and the same field data. Throws std::runtime_error.
void write_contacts_vtp(const Simulation& sim, const std::vector<NetworkContact>& contacts,
                        const std::string& path);

// The first of python3 (on PATH) and /usr/bin/python3 that imports matplotlib, or nothing.
std::optional<std::string> find_matplotlib_python();
// tools/force_network.py in the source tree.
std::string force_network_script();

// Draws png_path from files.contacts and files.particles with tools/force_network.py, and sets
// files.force_network_png; when no python with matplotlib is found, sets files.png_note instead. Throws
// std::runtime_error when the script fails.
void draw_force_network(SnapshotFiles& files, const std::string& png_path);

// Writes snapshot k of sim's current state: both .vtp files, and with png the force-network PNG when a python
// with matplotlib is found (otherwise png_note says so). Throws std::runtime_error when a file cannot be
// written or the plotting script fails.
SnapshotFiles write_snapshot(const Simulation& sim, const std::string& prefix, int k, bool png);

}  // namespace shearstudy
