#pragma once

#include "relicscan/cloud/synthetic_relic.h"

namespace relicscan::test {

using cloud::makeRelic;
using cloud::RelicSpec;
using cloud::SyntheticRelic;
using cloud::transformCloud;

} // namespace relicscan::test
