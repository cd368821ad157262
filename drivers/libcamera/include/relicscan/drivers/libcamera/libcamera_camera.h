#pragma once

#include <memory>
#include <string>

#include "relicscan/drivers/camera.h"
#include "relicscan/drivers/libcamera/libcamera_backend.h"
#include "relicscan/drivers/result.h"

namespace relicscan::drivers {

/* The V4L2 fourcc that describes the same memory layout as a libcamera (DRM) one, or 0. */
uint32_t lcToV4l2Fourcc(uint32_t drmFourcc);

/* Pure. "0", "1", ... = index in the list; anything else an id. -ENODEV listing the cameras. */
Result<LcCameraInfo> selectLibcameraCamera(const std::vector<LcCameraInfo> &cameras,
					   const std::string &target);

/*
 * A libcamera camera: one still stream, a request per buffer, always all but the one being
 * read queued. grab() takes the first completed request whose SensorTimestamp (start of
 * exposure of the first row) is at or after notBefore and, with a manual exposure set, whose
 * metadata ExposureTime is the one asked (a request queued before setControls() still carries
 * the old one). A SensorTimestamp more than 10 s from now (not CLOCK_MONOTONIC) or missing is
 * replaced by the completion time less a frame duration and the exposure: early, never late.
 */
class LibcameraCamera : public Camera
{
public:
	LibcameraCamera(std::string target, unsigned bufferCount, std::unique_ptr<LcBackend> backend);
	~LibcameraCamera() override;

	std::string description() const override;
	const LcCameraInfo &info() const { return info_; }
	const LcStreamConfig &stream() const { return stream_; }
	uint64_t staleDropped() const { return staleDropped_; }

protected:
	int doOpen(const CameraFormat &requested, CameraFormat &granted) override;
	int doSetControls(const CameraControls &controls) override;
	int doStart() override;
	int doStop() override;
	void doClose() override;
	int doGrab(int64_t notBeforeNs, int64_t deadlineNs, Frame &frame) override;

private:
	std::string target_;
	unsigned bufferCount_;
	std::unique_ptr<LcBackend> backend_;
	LcCameraInfo info_;
	LcStreamConfig stream_;
	LcControls controls_;
	PixelFormat output_ = PixelFormat::Grey8;
	int64_t frameDurationNs_ = 0;
	bool acquired_ = false;
	uint64_t staleDropped_ = 0;
};

} // namespace relicscan::drivers
