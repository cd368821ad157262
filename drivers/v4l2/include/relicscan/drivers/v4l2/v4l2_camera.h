#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "relicscan/drivers/camera.h"
#include "relicscan/drivers/v4l2/v4l2_format.h"
#include "relicscan/drivers/v4l2/v4l2_io.h"

namespace relicscan::drivers {

/*
 * A V4L2 capture device with mmap buffers. open() queries the capabilities, enumerates formats,
 * sizes and intervals, chooses with chooseV4l2Format(), sets format and rate and maps the
 * buffers; start() queues them and streams. grab() polls with the deadline, dequeues, drops
 * stale frames (exposure start before notBefore) and corrupt ones, converts, requeues.
 *
 * Exposure start from the buffer timestamp (CLOCK_MONOTONIC): with TSTAMP_SRC_SOE it is the
 * timestamp; with end-of-frame timestamps it is taken as timestamp - frame interval - exposure
 * (the readout takes at most a frame interval): early rather than late, so a frame is never
 * wrongly taken as fresh. The exposure is the one in force when the frame was exposed, not the
 * one set now: the last changes are kept with their times, and a frame is dated by each exposure
 * whose time span holds the start it gives (timestamp less that exposure); when several do (a
 * frame in flight while a shorter exposure was set), the earliest start.
 */
class V4l2Camera : public Camera
{
public:
	V4l2Camera(std::string path, unsigned bufferCount, std::unique_ptr<V4l2Io> io);
	~V4l2Camera() override;

	std::string description() const override;

	/* What open() chose, and the device's own words. */
	const V4l2FormatChoice &choice() const { return choice_; }
	const std::string &driverName() const { return driver_; }
	const std::string &cardName() const { return card_; }
	size_t bufferCount() const { return buffers_.size(); }
	/* Frames dropped by grab() since open(): stale (exposed too early) and corrupt. */
	uint64_t staleDropped() const { return staleDropped_; }
	uint64_t corruptDropped() const { return corruptDropped_; }

protected:
	int doOpen(const CameraFormat &requested, CameraFormat &granted) override;
	int doSetControls(const CameraControls &controls) override;
	int doStart() override;
	int doStop() override;
	void doClose() override;
	int doGrab(int64_t notBeforeNs, int64_t deadlineNs, Frame &frame) override;
	CameraControls doReadControls() const override;

private:
	struct Buffer {
		void *address = nullptr;
		size_t length = 0;
	};

	int setControl(uint32_t id, const char *name, double value, int64_t *applied = nullptr);
	/* Records a change of the exposure (0: automatic, unknown) at the time it was set. */
	void noteExposure(int64_t exposureNs);
	/* The start of a frame's first row's exposure from its timestamp; readoutNs is added for
	 * end-of-frame timestamps. */
	int64_t exposureStartOf(int64_t timestampNs, int64_t readoutNs) const;
	int queue(uint32_t index);
	int gone(const char *what);
	void unmapAll();

	std::string path_;
	unsigned wantBuffers_;
	std::unique_ptr<V4l2Io> io_;
	int fd_ = -1;
	std::string driver_;
	std::string card_;
	V4l2FormatChoice choice_;
	PixelFormat output_ = PixelFormat::Grey8;
	uint32_t bytesPerLine_ = 0;
	uint32_t sizeImage_ = 0;
	int64_t frameIntervalNs_ = 0;
	int64_t exposureNs_ = 0; // manual exposure, 0 when automatic
	struct ExposureChange {
		int64_t sinceNs;
		int64_t exposureNs; // 0: automatic
	};
	static constexpr size_t kExposureHistory = 8; // far more than the frames in flight
	std::vector<ExposureChange> exposureHistory_;   // oldest first
	std::vector<Buffer> buffers_;
	uint64_t staleDropped_ = 0;
	uint64_t corruptDropped_ = 0;
};

} // namespace relicscan::drivers
