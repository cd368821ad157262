#pragma once

#include <memory>
#include <string>

#include "relicscan/drivers/drm/drm_backend.h"
#include "relicscan/drivers/image.h"
#include "relicscan/drivers/projector.h"

namespace relicscan::drivers {

/*
 * Pure. The mode for a connector: "" = its preferred (else the first, the kernel lists the best
 * first); "WxH" = that size, the preferred one if it is, else the highest refresh; "WxH@Hz" = that
 * size within 0.5 Hz. -EINVAL listing the modes there are.
 */
Result<DrmMode> chooseDrmMode(const std::vector<DrmMode> &modes, const std::string &request);

/* Pure. Copies an image into an XRGB8888 buffer, centred, black around, cropped if larger. */
void blitToXrgb(const ImageView &image, uint8_t *dst, uint32_t dstWidth, uint32_t dstHeight,
		uint32_t dstPitch);

/*
 * The projector on a DRM/KMS display: a connected connector (or the configured one), its mode,
 * two dumb buffers flipped at vblank. show() draws into the back buffer, flips, waits for the
 * flip event and reports its vblank timestamp. close() restores what the CRTC showed before.
 */
class DrmProjector : public Projector
{
public:
	DrmProjector(std::string path, ProjectorConfig config, std::unique_ptr<DrmBackend> backend);
	~DrmProjector() override;

	std::string description() const override;
	const std::string &connectorName() const { return connectorName_; }
	uint32_t crtcId() const { return crtcId_; }
	/* Flip events that came late or for an older flip (counted, not errors). */
	uint64_t strayEvents() const { return stray_; }

	static constexpr int kFlipTimeoutMs = 1000;

protected:
	int doOpen(DisplayMode &mode) override;
	int doShow(const ImageView &image, int64_t &shownAtNs) override;
	void doClose() override;

private:
	int waitForFlip(uint64_t userData, int64_t &shownAtNs);
	void release();

	std::string path_;
	ProjectorConfig config_;
	std::unique_ptr<DrmBackend> backend_;
	std::string connectorName_;
	uint32_t connectorId_ = 0;
	uint32_t crtcId_ = 0;
	DrmMode mode_;
	DrmBuffer buffers_[2];
	int front_ = 0;
	uint64_t flips_ = 0;
	bool flipPending_ = false;
	bool saved_ = false;
	bool opened_ = false;
	uint64_t stray_ = 0;
};

} // namespace relicscan::drivers
