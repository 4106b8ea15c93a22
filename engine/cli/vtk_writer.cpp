// The VTK XML PolyData files of `shearstudy snapshot` (snapshot.h): ASCII, every double in its shortest
// round-trip form, the scene's box, Lees-Edwards offset, shear rate and strain as field data.
#include <cstddef>
#include <iterator>
#include <string_view>
#include <utility>

#include <fmt/format.h>

#include "engine/cli/snapshot.h"
#include "engine/cli/snapshot_files.h"

namespace shearstudy {

namespace {

using snapshot_files::kVtpStart;
using snapshot_files::write_output_file;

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
  write_output_file(path, std::string_view(out.data(), out.size()));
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
  write_output_file(path, std::string_view(out.data(), out.size()));
}

}  // namespace shearstudy
