// Brute-force references for the neighbour search, shared by the tests: every touching pair found by trying
// every periodic and Lees-Edwards image explicitly (not through LeesEdwardsBox::minimum_image), by particle ids.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <set>
#include <utility>

#include "sim/lees_edwards.h"
#include "sim/particles.h"

namespace shearstudy::testing_support {

using IdPairs = std::set<std::pair<std::uint32_t, std::uint32_t>>;

// y images -1..1 with their x shift, x images -2..2 (a shifted image can sit up to one box beyond), z -1..1.
inline IdPairs brute_force_contacts(const Particles& p, const LeesEdwardsBox& box) {
  IdPairs pairs;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      double best = 1e300;
      for (int iy = -1; iy <= 1; ++iy)
        for (int ix = -2; ix <= 2; ++ix)
          for (int iz = -1; iz <= 1; ++iz) {
            const double dx = p.x[i] - (p.x[j] + ix * box.a + iy * box.offset);
            const double dy = p.y[i] - (p.y[j] + iy * box.b);
            const double dz = p.z[i] - (p.z[j] + iz * box.c);
            best = std::min(best, dx * dx + dy * dy + dz * dz);
          }
      const double contact = p.radius[i] + p.radius[j];
      if (best < contact * contact) pairs.insert({std::min(p.id[i], p.id[j]), std::max(p.id[i], p.id[j])});
    }
  return pairs;
}

}  // namespace shearstudy::testing_support
