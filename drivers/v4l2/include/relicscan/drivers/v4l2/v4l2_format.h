#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "relicscan/drivers/camera.h"
#include "relicscan/drivers/result.h"

namespace relicscan::drivers {

/* One (pixel format, size) a device offers, with its frame rates. */
struct V4l2SizeOption {
	uint32_t fourcc = 0;
	uint32_t width = 0;
	uint32_t height = 0;
	std::vector<double> fps; // discrete rates; empty: unknown (the driver's default)
};

struct V4l2FormatChoice {
	uint32_t fourcc = 0;
	uint32_t width = 0;
	uint32_t height = 0;
	double fps = 0.0; // 0: leave the device's rate
};

/* Pixel formats this driver converts from, best first for an output format. */
std::vector<uint32_t> v4l2Preference(PixelFormat output);
bool v4l2CanConvert(uint32_t fourcc, PixelFormat output);
std::string fourccName(uint32_t fourcc);

/*
 * Pure. The size first (resolution matters most for triangulation): the requested one if offered
 * in any usable format, else the smallest that covers it, else the largest. Then the best pixel
 * format at that size (uncompressed before MJPEG). Then the frame rate nearest the request,
 * preferring one at least as fast. -ENOTSUP when no offered format converts to the output.
 */
Result<V4l2FormatChoice> chooseV4l2Format(const std::vector<V4l2SizeOption> &options,
					  const CameraFormat &request);

} // namespace relicscan::drivers
