// The run whose checkpoints tests/fuzz/fuzz_checkpoint.cpp opens and fuzz_checkpoint_seeds.cpp writes: a 3 D box
// at C = 0.15, eight particles, so that a whole checkpoint is a few kilobytes and one input costs microseconds.
#pragma once

#include "engine/study/run_spec.h"

namespace shearstudy {

inline RunSpec fuzz_run_spec() {
  RunSpec spec;
  spec.scene.volume_fraction = 0.15;
  spec.scene.kstar = 2e3;
  spec.scene.box = {3.0, 3.0, 3.0};
  spec.sample_interval_strain = 0.05;
  spec.steady.check_interval_strain = 0.25;
  spec.steady.min_strain = 1.0;
  spec.steady.max_strain = 2.0;
  return spec;
}

}  // namespace shearstudy
