#pragma once

#include <memory>
#include <vector>

#include "relicscan/drivers/libcamera/libcamera_backend.h"
#include "relicscan/drivers/result.h"

namespace relicscan::drivers {

/* libcamera 0.0.3 (the only file that calls it). One CameraManager per process, shared. */
std::unique_ptr<LcBackend> makeLibcameraSession();

struct LcCameraListing {
	LcCameraInfo info;
	std::vector<LcStreamOption> stillFormats;
	std::string error;
};

/* Every camera libcamera sees, with its still-stream formats (hw-check). */
Result<std::vector<LcCameraListing>> listLibcameraCameras();

} // namespace relicscan::drivers
