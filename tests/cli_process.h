// The shared test helpers live in tests/test_support.h; this name (and testing_cli) stays while branches that
// include it merge.
#pragma once

#include "tests/test_support.h"

namespace shearstudy {
namespace testing_cli = testing_support;
}  // namespace shearstudy
