// The shared test helpers live in tests/test_support.h; this name stays while branches that include it merge.
#pragma once

#include "tests/test_support.h"
