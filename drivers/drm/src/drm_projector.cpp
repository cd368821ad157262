#include "relicscan/drivers/drm/drm_projector.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "relicscan/common/log.h"
#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

namespace {

const auto &logger()
{
	static const auto l = log::category("drm");
	return l;
}

/* SETCRTC and PAGE_FLIP need DRM master: EACCES once it is lost. */
constexpr const char *kNotMaster =
	" (no longer DRM master: another program, or logind on a VT switch, took the display)";

std::string modeList(const std::vector<DrmMode> &modes)
{
	std::string s;
	for (const auto &m : modes) {
		char buf[48];
		std::snprintf(buf, sizeof(buf), "%ux%u@%.2f", m.width, m.height, m.refreshHz);
		s += (s.empty() ? "" : ", ") + std::string(buf);
	}
	return s.empty() ? "none" : s;
}

} // namespace

Result<DrmMode> chooseDrmMode(const std::vector<DrmMode> &modes, const std::string &request)
{
	using R = Result<DrmMode>;
	if (modes.empty())
		return R::failure(-ENODEV, "the display reports no modes");
	if (request.empty()) {
		for (const auto &m : modes)
			if (m.preferred)
				return m;
		return modes.front();
	}
	auto want = parseDisplayMode(request);
	if (!want)
		return R::failure(want.error(), want.message());
	const DrmMode *best = nullptr;
	for (const auto &m : modes) {
		if (m.width != want->width || m.height != want->height)
			continue;
		if (want->refreshHz > 0.0) {
			if (std::abs(m.refreshHz - want->refreshHz) > 0.5)
				continue;
			if (!best || std::abs(m.refreshHz - want->refreshHz) < std::abs(best->refreshHz - want->refreshHz))
				best = &m;
		} else if (!best || (m.preferred && !best->preferred) ||
			   (m.preferred == best->preferred && m.refreshHz > best->refreshHz)) {
			best = &m;
		}
	}
	if (!best)
		return R::failure(-EINVAL, "no mode " + request + " (the display has: " + modeList(modes) + ")");
	return *best;
}

void blitToXrgb(const ImageView &image, uint8_t *dst, uint32_t dw, uint32_t dh, uint32_t pitch)
{
	for (uint32_t y = 0; y < dh; ++y)
		std::memset(dst + size_t(y) * pitch, 0, size_t(dw) * 4);
	/* Offsets of the image in the screen (negative: the image is cropped). */
	const int64_t ox = (int64_t(dw) - image.width) / 2;
	const int64_t oy = (int64_t(dh) - image.height) / 2;
	const uint32_t x0 = uint32_t(std::max<int64_t>(0, ox)), y0 = uint32_t(std::max<int64_t>(0, oy));
	const uint32_t x1 = uint32_t(std::min<int64_t>(dw, ox + image.width));
	const uint32_t y1 = uint32_t(std::min<int64_t>(dh, oy + image.height));
	const bool grey = image.format == PixelFormat::Grey8;
	for (uint32_t y = y0; y < y1; ++y) {
		const uint8_t *src = image.row(uint32_t(int64_t(y) - oy));
		auto *out = reinterpret_cast<uint32_t *>(dst + size_t(y) * pitch);
		for (uint32_t x = x0; x < x1; ++x) {
			const uint32_t sx = uint32_t(int64_t(x) - ox);
			uint32_t r, g, b;
			if (grey) {
				r = g = b = src[sx];
			} else {
				r = src[3 * sx];
				g = src[3 * sx + 1];
				b = src[3 * sx + 2];
			}
			out[x] = 0xff000000u | (r << 16) | (g << 8) | b; // XRGB8888, little endian
		}
	}
}

DrmProjector::DrmProjector(std::string path, ProjectorConfig config, std::unique_ptr<DrmBackend> backend)
	: path_(std::move(path)), config_(std::move(config)), backend_(std::move(backend))
{
}

DrmProjector::~DrmProjector()
{
	close();
}

std::string DrmProjector::description() const
{
	std::string d = "drm:" + path_;
	if (!connectorName_.empty())
		d += " " + connectorName_ + " " + mode_.name;
	return d;
}

int DrmProjector::doOpen(DisplayMode &mode)
{
	if (int ret = backend_->open(path_); ret < 0)
		return fail(ret, path_ + ": " + errorName(ret) +
					 (ret == -EACCES ? " (is the user in the video group?)" : "") +
					 (ret == -EBUSY ? " (another program is DRM master: a desktop?)" : "") +
					 (ret == -ENOTSUP ? " (no KMS or no dumb buffers: a render-only card such as v3d?)"
							  : ""));
	opened_ = true;
	auto bail = [&](int ret, std::string why) {
		release();
		return fail(ret, std::move(why));
	};

	std::vector<DrmConnectorInfo> connectors;
	if (int ret = backend_->connectors(connectors); ret < 0)
		return bail(ret, path_ + ": reading connectors: " + errorName(ret));
	const DrmConnectorInfo *chosen = nullptr;
	std::string seen;
	for (const auto &c : connectors) {
		seen += (seen.empty() ? "" : ", ") + c.name + (c.connected ? " connected" : " disconnected");
		if (!chosen && c.connected && (config_.connector.empty() || c.name == config_.connector))
			chosen = &c;
	}
	if (!chosen)
		return bail(-ENODEV, path_ + ": " +
					     (config_.connector.empty() ? std::string("no connected display")
									: "connector " + config_.connector + " not connected") +
					     " (" + (seen.empty() ? "no connectors" : seen) + ")");
	if (chosen->crtcs.empty())
		return bail(-ENODEV, path_ + ": no CRTC can drive " + chosen->name);
	auto m = chooseDrmMode(chosen->modes, config_.mode);
	if (!m)
		return bail(m.error(), chosen->name + ": " + m.message());
	mode_ = *m;
	connectorId_ = chosen->id;
	connectorName_ = chosen->name;
	crtcId_ = chosen->crtcs.front();

	if (int ret = backend_->saveCrtc(crtcId_); ret < 0)
		return bail(ret, "saving CRTC " + std::to_string(crtcId_) + ": " + errorName(ret));
	saved_ = true;
	for (auto &b : buffers_) {
		if (int ret = backend_->createBuffer(mode_.width, mode_.height, b); ret < 0)
			return bail(ret, "dumb buffer " + std::to_string(mode_.width) + "x" +
						 std::to_string(mode_.height) + ": " + errorName(ret));
		for (uint32_t y = 0; y < b.height; ++y)
			std::memset(b.map + size_t(y) * b.pitch, 0, size_t(b.width) * 4);
	}
	front_ = 0;
	if (int ret = backend_->setCrtc(crtcId_, buffers_[0].fbId, connectorId_, mode_); ret < 0)
		return bail(ret, "setting " + connectorName_ + " to " + mode_.name + ": " + errorName(ret) +
					 (ret == -EACCES ? kNotMaster : ""));
	if (!backend_->monotonicTimestamps())
		logger()->warn("{}: vblank timestamps are not CLOCK_MONOTONIC; using the event's arrival", path_);
	mode.width = mode_.width;
	mode.height = mode_.height;
	mode.refreshHz = mode_.refreshHz;
	mode.name = mode_.name;
	logger()->info("{}: {} {}x{}@{:.2f} on CRTC {}", path_, connectorName_, mode_.width, mode_.height,
		       mode_.refreshHz, crtcId_);
	return 0;
}

int DrmProjector::waitForFlip(uint64_t userData, int64_t &shownAtNs)
{
	const int64_t deadline = backend_->nowNs() + int64_t(kFlipTimeoutMs) * kNsPerMs;
	for (;;) {
		const int64_t left = deadline - backend_->nowNs();
		if (left <= 0)
			return fail(-ETIMEDOUT, connectorName_ + ": no page-flip event within " +
							std::to_string(kFlipTimeoutMs) + " ms (display off?)");
		DrmFlipEvent ev;
		int ret = backend_->waitFlip(int((left + kNsPerMs - 1) / kNsPerMs), ev);
		if (ret == -ETIMEDOUT)
			continue;
		if (ret == -ENODEV)
			return fail(ret, path_ + ": display gone");
		if (ret < 0)
			return fail(ret, path_ + ": waiting for the flip: " + errorName(ret));
		if (ev.userData != userData) {
			++stray_;
			continue;
		}
		shownAtNs = backend_->monotonicTimestamps() ? ev.timestampNs : backend_->nowNs();
		return 0;
	}
}

int DrmProjector::doShow(const ImageView &image, int64_t &shownAtNs)
{
	if (flipPending_) {
		/* A flip that timed out before: it must land before the buffer is touched again. */
		int64_t ignored = 0;
		if (int ret = waitForFlip(flips_, ignored); ret < 0)
			return ret;
		flipPending_ = false;
		front_ = 1 - front_;
	}
	const int back = 1 - front_;
	DrmBuffer &b = buffers_[back];
	blitToXrgb(image, b.map, b.width, b.height, b.pitch);
	const uint64_t id = ++flips_;
	/* EBUSY: the CRTC's previous commit (the mode set, a flip) has not finished, or the CRTC is
	 * off after a hotplug. Asked again once a refresh until the flip timeout, then reported. */
	const int64_t busyUntil = backend_->nowNs() + int64_t(kFlipTimeoutMs) * kNsPerMs;
	const int refreshMs = mode_.refreshHz > 0.0 ? std::max(1, int(std::ceil(1000.0 / mode_.refreshHz))) : 17;
	int ret;
	int busy = 0;
	while ((ret = backend_->pageFlip(crtcId_, b.fbId, id)) == -EBUSY && backend_->nowNs() < busyUntil) {
		++busy;
		DrmFlipEvent ev;
		if (backend_->waitFlip(refreshMs, ev) == 0)
			++stray_; // nothing of ours is pending: an old flip's event
	}
	if (busy)
		logger()->debug("{}: page flip busy {} times", path_, busy);
	if (ret == -ENODEV)
		return fail(ret, path_ + ": display gone");
	if (ret == -EBUSY)
		return fail(ret, connectorName_ + ": page flip: " + errorName(ret) + " for " +
					 std::to_string(kFlipTimeoutMs) + " ms (a previous commit never finished, or the CRTC is off)");
	if (ret < 0)
		return fail(ret, connectorName_ + ": page flip: " + errorName(ret) + (ret == -EACCES ? kNotMaster : ""));
	flipPending_ = true;
	if ((ret = waitForFlip(id, shownAtNs)) < 0)
		return ret;
	flipPending_ = false;
	front_ = back;
	return 0;
}

void DrmProjector::release()
{
	if (flipPending_) {
		int64_t ignored = 0;
		if (waitForFlip(flips_, ignored) == 0)
			flipPending_ = false;
	}
	if (saved_) {
		if (int ret = backend_->restoreCrtc(crtcId_, connectorId_); ret < 0)
			logger()->warn("{}: restoring the previous mode: {}", path_, errorName(ret));
		saved_ = false;
	}
	for (auto &b : buffers_)
		if (b.fbId || b.handle)
			backend_->destroyBuffer(b);
	for (auto &b : buffers_)
		b = {};
	if (opened_)
		backend_->close();
	opened_ = false;
}

void DrmProjector::doClose()
{
	release();
}

} // namespace relicscan::drivers
