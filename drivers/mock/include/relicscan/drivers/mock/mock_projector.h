#pragma once

#include "relicscan/drivers/image.h"
#include "relicscan/drivers/mock/mock_faults.h"
#include "relicscan/drivers/projector.h"

namespace relicscan::drivers {

/* A projector that keeps a copy of the last image shown; on screen "now". */
class MockProjector : public Projector
{
public:
	explicit MockProjector(DisplayMode mode = {1920, 1080, 60.0, "1920x1080"}, MockFaults faults = {})
		: recorder_(faults), configured_(std::move(mode))
	{
	}

	std::string description() const override { return "mock projector " + configured_.name; }
	MockRecorder &recorder() { return recorder_; }
	/* The last image shown, as a packed frame (timestampNs = when it was shown). */
	const Frame &lastImage() const { return last_; }
	size_t shownCount() const { return shown_; }

protected:
	int doOpen(DisplayMode &mode) override;
	int doShow(const ImageView &image, int64_t &shownAtNs) override;
	void doClose() override;

private:
	MockRecorder recorder_;
	DisplayMode configured_;
	Frame last_;
	size_t shown_ = 0;
};

} // namespace relicscan::drivers
