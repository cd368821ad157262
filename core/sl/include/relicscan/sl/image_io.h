#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "relicscan/common/status.h"
#include "relicscan/sl/image.h"

namespace relicscan::sl {

/* A PNG read with libpng: grey (any bit depth; 16-bit kept in levels16), RGB, or converted. */
struct PngReadResult {
	Status status;
	Image image;                   // 8 bit, channels as asked
	std::vector<uint16_t> levels16; // grey 16-bit images only, full precision
};

/* channels: 1 = grey (colour is converted to luminance), 3 = RGB. */
PngReadResult readPng(const std::filesystem::path &path, int channels);

} // namespace relicscan::sl
