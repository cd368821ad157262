#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/status.h"
#include "relicscan/unfold/image.h"

namespace relicscan::unfold {

/* Writes a PNG atomically with its pixel density (pHYs) set from dpi. */
Status writePng(const std::filesystem::path &path, ImageView image, double dpi, FileSync sync = FileSync::Now);

/* Encodes a PNG in memory (with pHYs). */
std::vector<uint8_t> encodePng(ImageView image, double dpi);

} // namespace relicscan::unfold
