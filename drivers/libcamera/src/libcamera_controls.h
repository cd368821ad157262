#pragma once

/*
 * What libcamera_session.cpp does with libcamera's types that needs no camera: building a
 * request's controls, reading a completion's status, checking the planes of a buffer. Private
 * to the session (libcamera's headers) and its tests, which run them on the real libcamera.
 */
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <libcamera/controls.h>
#include <libcamera/framebuffer.h>
#include <libcamera/request.h>

#include "relicscan/drivers/libcamera/libcamera_backend.h"
#include "relicscan/drivers/result.h"

namespace relicscan::drivers {

/*
 * Sets the controls of c that the camera has (supported: its Camera::controls(); nullptr: all)
 * and returns the names of those it has not, which are not sent: libcamera would refuse each with
 * an error on every request (a UVC camera has no FrameDurationLimits, AwbEnable or ColourGains).
 * ColourTemperature is never sent (metadata only in 0.0.3: manual white balance is ColourGains).
 */
std::vector<std::string> applyLcControls(libcamera::ControlList &list, const LcControls &c,
					 const libcamera::ControlInfoMap *supported);

/* A completion as the driver reads it: cancelled (the request, or its buffer not a success) and
 * error (the buffer's FrameError). */
struct LcOutcome {
	bool cancelled = false;
	bool error = false;
};
LcOutcome lcOutcome(libcamera::Request::Status request, std::optional<libcamera::FrameMetadata::Status> buffer);

/* One plane of a FrameBuffer: its dmabuf, offset and length. */
struct LcPlane {
	int fd = -1;
	uint64_t offset = 0;
	uint64_t length = 0;
};
/* The one mapping that covers a buffer (from offset 0 of its dmabuf) and where its first plane
 * starts in it. The converters read the planes back to back: planes in other dmabufs, or with a
 * gap or overlap between them, are -ENOTSUP; no planes or an empty one -EINVAL. */
struct LcMapping {
	size_t length = 0;
	size_t dataOffset = 0;
};
Result<LcMapping> lcMapping(const std::vector<LcPlane> &planes);

} // namespace relicscan::drivers
