#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "relicscan/drivers/camera.h"
#include "relicscan/drivers/v4l2/v4l2_format.h"
#include "relicscan/drivers/v4l2/v4l2_io.h"

namespace relicscan::drivers {

/*
 * Every (format, size) of an open capture node, with frame rates. Stepwise and continuous sizes
 * give their largest and hint's size snapped into range; stepwise rates their ends (and hint's
 * rate when inside).
 */
int enumerateV4l2Formats(V4l2Io &io, int fd, const CameraFormat &hint,
			 std::vector<V4l2SizeOption> &options);

struct V4l2ControlInfo {
	uint32_t id = 0;
	std::string name;
	int64_t minimum = 0;
	int64_t maximum = 0;
	int64_t step = 0;
	int64_t defaultValue = 0;
	int64_t value = 0;
	bool readable = true;
};

struct V4l2DeviceInfo {
	std::string path;
	std::string driver;
	std::string card;
	std::string bus;
	bool capture = false; // a single-planar streaming capture node (what V4l2Camera takes)
	std::vector<V4l2SizeOption> formats;
	std::vector<V4l2ControlInfo> controls;
	std::string error; // why it could not be read, else empty
};

/* What hw-check lists: each /dev/video* with capabilities, formats and controls. */
std::vector<V4l2DeviceInfo> probeV4l2Devices(V4l2Io &io);

} // namespace relicscan::drivers
