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

/* {red, blue} gains that make a blackbody of kelvin grey (an approximation of Planck's locus
 * in sRGB; a sensor's own tuning differs by a few per cent). Pure. */
std::pair<double, double> colourGainsForKelvin(double kelvin);

/*
 * A libcamera camera: one still stream, a request per buffer, always all but the one being
 * read queued; a request that completes cancelled or with a frame error is queued again (else
 * after a few errors nothing is queued and every grab times out). grab() takes the first
 * completed request whose exposure began at or after notBefore and, with a manual exposure set,
 * whose metadata ExposureTime is the one asked (a request queued before setControls() still
 * carries the old one). Exposure start = SensorTimestamp less the frame's ExposureTime:
 * SensorTimestamp is the start of frame, i.e. the end of the first row's exposure, on the
 * Raspberry Pi pipeline. A SensorTimestamp more than 10 s from now (not CLOCK_MONOTONIC) or
 * missing is replaced by the completion time less a frame duration and the exposure: early,
 * never late. setControls() refuses an exposure longer than the frame duration the fps pins
 * (FrameDurationLimits {d, d}): every frame would be stale.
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
	/* Requests that came back cancelled or with a frame error, and were queued again. */
	uint64_t failedRequeued() const { return failedRequeued_; }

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
	LcControlSupport support_;
	PixelFormat output_ = PixelFormat::Grey8;
	int64_t frameDurationNs_ = 0;
	bool acquired_ = false;
	uint64_t staleDropped_ = 0;
	uint64_t failedRequeued_ = 0;
};

} // namespace relicscan::drivers
