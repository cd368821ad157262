#pragma once

#include <functional>

#include "relicscan/drivers/camera.h"
#include "relicscan/drivers/mock/mock_faults.h"

namespace relicscan::drivers {

/*
 * A camera that grants any format and makes frames on demand: exposure start = max(now,
 * notBefore), sequence counting up, pixels from a generator (default: a ramp with the sequence
 * number in the first pixel).
 */
class MockCamera : public Camera
{
public:
	using Generator = std::function<void(Frame &frame)>;

	explicit MockCamera(MockFaults faults = {}) : recorder_(faults) {}

	std::string description() const override { return "mock camera"; }
	MockRecorder &recorder() { return recorder_; }
	void setGenerator(Generator generator) { generator_ = std::move(generator); }
	const CameraControls &controls() const { return controls_; }

protected:
	int doOpen(const CameraFormat &requested, CameraFormat &granted) override;
	int doSetControls(const CameraControls &controls) override;
	int doStart() override;
	int doStop() override;
	void doClose() override;
	int doGrab(int64_t notBeforeNs, int64_t deadlineNs, Frame &frame) override;

private:
	MockRecorder recorder_;
	Generator generator_;
	CameraControls controls_;
	CameraFormat format_;
	uint64_t sequence_ = 0;
	int64_t lastTimestampNs_ = 0;
};

} // namespace relicscan::drivers
