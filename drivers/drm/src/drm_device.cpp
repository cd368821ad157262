/* The only file that calls libdrm. */
#include "relicscan/drivers/drm/drm_device.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <poll.h>
#include <sys/mman.h>
#include <unistd.h>

#include <drm_fourcc.h>
#include <xf86drm.h>
#include <xf86drmMode.h>

#include "relicscan/common/log.h"
#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

namespace {

const auto &logger()
{
	static const auto l = log::category("drm");
	return l;
}

std::string connectorName(const drmModeConnector *c)
{
	const char *type = drmModeGetConnectorTypeName(c->connector_type);
	return std::string(type ? type : "Unknown") + "-" + std::to_string(c->connector_type_id);
}

/* Reads the connectors of an open card; raw modes per connector into *raw when given. */
int readConnectors(int fd, std::vector<DrmConnectorInfo> &out,
		   std::vector<std::pair<uint32_t, std::vector<drmModeModeInfo>>> *raw)
{
	drmModeRes *res = drmModeGetResources(fd);
	if (!res)
		return errno ? -errno : -ENODEV;
	for (int i = 0; i < res->count_connectors; ++i) {
		drmModeConnector *c = drmModeGetConnector(fd, res->connectors[i]);
		if (!c)
			continue;
		DrmConnectorInfo info;
		info.id = c->connector_id;
		info.name = connectorName(c);
		info.connected = c->connection == DRM_MODE_CONNECTED;
		std::vector<drmModeModeInfo> modes;
		for (int m = 0; m < c->count_modes; ++m) {
			const drmModeModeInfo &mi = c->modes[m];
			DrmMode mode;
			mode.width = mi.hdisplay;
			mode.height = mi.vdisplay;
			mode.refreshHz = (mi.htotal && mi.vtotal)
						 ? double(mi.clock) * 1000.0 / (double(mi.htotal) * mi.vtotal)
						 : double(mi.vrefresh);
			if (mi.flags & DRM_MODE_FLAG_INTERLACE)
				mode.refreshHz *= 2.0;
			mode.preferred = mi.type & DRM_MODE_TYPE_PREFERRED;
			mode.name = mi.name;
			mode.index = m;
			info.modes.push_back(mode);
			modes.push_back(mi);
		}
		/* The CRTC driving it now first, then every one its encoders can use. */
		uint32_t current = 0;
		if (c->encoder_id) {
			if (drmModeEncoder *e = drmModeGetEncoder(fd, c->encoder_id)) {
				current = e->crtc_id;
				drmModeFreeEncoder(e);
			}
		}
		if (current)
			info.crtcs.push_back(current);
		for (int e = 0; e < c->count_encoders; ++e) {
			drmModeEncoder *enc = drmModeGetEncoder(fd, c->encoders[e]);
			if (!enc)
				continue;
			for (int k = 0; k < res->count_crtcs; ++k)
				if ((enc->possible_crtcs & (1u << k)) &&
				    std::find(info.crtcs.begin(), info.crtcs.end(), res->crtcs[k]) == info.crtcs.end())
					info.crtcs.push_back(res->crtcs[k]);
			drmModeFreeEncoder(enc);
		}
		if (raw)
			raw->push_back({info.id, std::move(modes)});
		out.push_back(std::move(info));
		drmModeFreeConnector(c);
	}
	drmModeFreeResources(res);
	return 0;
}

class LibdrmBackend : public DrmBackend
{
public:
	~LibdrmBackend() override { close(); }

	int open(const std::string &path) override
	{
		fd_ = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
		if (fd_ < 0)
			return -errno;
		uint64_t cap = 0;
		if (drmGetCap(fd_, DRM_CAP_DUMB_BUFFER, &cap) < 0 || !cap) {
			close();
			return -ENOTSUP;
		}
		/* The first opener of a card is master already (SET_MASTER is then a no-op). A file that
		 * is not has found another master there: SET_MASTER gives EBUSY, or EACCES without
		 * CAP_SYS_ADMIN, and drmIsMaster's probe overwrites errno with its own EACCES; either way
		 * the card is another program's (a desktop, a display manager). */
		if (drmSetMaster(fd_) < 0) {
			const int err = errno;
			if (!drmIsMaster(fd_)) {
				logger()->debug("{}: SET_MASTER: {}", path, errorName(-err));
				close();
				return -EBUSY;
			}
		}
		cap = 0;
		monotonic_ = drmGetCap(fd_, DRM_CAP_TIMESTAMP_MONOTONIC, &cap) == 0 && cap;
		return 0;
	}

	void close() override
	{
		if (saved_) {
			drmModeFreeCrtc(saved_);
			saved_ = nullptr;
		}
		if (fd_ >= 0) {
			drmDropMaster(fd_);
			::close(fd_);
		}
		fd_ = -1;
	}

	bool monotonicTimestamps() override { return monotonic_; }

	int connectors(std::vector<DrmConnectorInfo> &out) override
	{
		raw_.clear();
		return readConnectors(fd_, out, &raw_);
	}

	int saveCrtc(uint32_t crtcId) override
	{
		if (saved_)
			drmModeFreeCrtc(saved_);
		saved_ = drmModeGetCrtc(fd_, crtcId);
		return saved_ ? 0 : (errno ? -errno : -ENOENT);
	}

	int restoreCrtc(uint32_t crtcId, uint32_t connectorId) override
	{
		if (!saved_)
			return -ENOENT;
		uint32_t conn = connectorId;
		int ret = saved_->mode_valid
				  ? drmModeSetCrtc(fd_, crtcId, saved_->buffer_id, saved_->x, saved_->y, &conn, 1,
						   &saved_->mode)
				  : drmModeSetCrtc(fd_, crtcId, 0, 0, 0, nullptr, 0, nullptr);
		return ret < 0 ? -errno : 0;
	}

	int createBuffer(uint32_t width, uint32_t height, DrmBuffer &b) override
	{
		drm_mode_create_dumb create{};
		create.width = width;
		create.height = height;
		create.bpp = 32;
		if (drmIoctl(fd_, DRM_IOCTL_MODE_CREATE_DUMB, &create) < 0)
			return -errno;
		b.width = width;
		b.height = height;
		b.handle = create.handle;
		b.pitch = create.pitch;
		b.size = create.size;
		uint32_t handles[4] = {b.handle}, pitches[4] = {b.pitch}, offsets[4] = {0};
		if (drmModeAddFB2(fd_, width, height, DRM_FORMAT_XRGB8888, handles, pitches, offsets, &b.fbId, 0) < 0) {
			int err = -errno;
			destroyBuffer(b);
			return err;
		}
		drm_mode_map_dumb map{};
		map.handle = b.handle;
		if (drmIoctl(fd_, DRM_IOCTL_MODE_MAP_DUMB, &map) < 0) {
			int err = -errno;
			destroyBuffer(b);
			return err;
		}
		void *p = mmap(nullptr, b.size, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, off_t(map.offset));
		if (p == MAP_FAILED) {
			int err = -errno;
			destroyBuffer(b);
			return err;
		}
		b.map = static_cast<uint8_t *>(p);
		return 0;
	}

	void destroyBuffer(DrmBuffer &b) override
	{
		if (b.map)
			munmap(b.map, b.size);
		if (b.fbId)
			drmModeRmFB(fd_, b.fbId);
		if (b.handle) {
			drm_mode_destroy_dumb d{};
			d.handle = b.handle;
			drmIoctl(fd_, DRM_IOCTL_MODE_DESTROY_DUMB, &d);
		}
		b = {};
	}

	int setCrtc(uint32_t crtcId, uint32_t fbId, uint32_t connectorId, const DrmMode &mode) override
	{
		for (auto &[id, modes] : raw_) {
			if (id != connectorId)
				continue;
			if (mode.index < 0 || size_t(mode.index) >= modes.size())
				return -EINVAL;
			uint32_t conn = connectorId;
			return drmModeSetCrtc(fd_, crtcId, fbId, 0, 0, &conn, 1, &modes[size_t(mode.index)]) < 0 ? -errno : 0;
		}
		return -ENOENT;
	}

	int pageFlip(uint32_t crtcId, uint32_t fbId, uint64_t userData) override
	{
		/* The kernel allows one pending flip per CRTC (-EBUSY otherwise): one id to remember. */
		int ret = drmModePageFlip(fd_, crtcId, fbId, DRM_MODE_PAGE_FLIP_EVENT, this);
		if (ret < 0)
			return -errno;
		pendingUserData_ = userData;
		return 0;
	}

	int waitFlip(int timeoutMs, DrmFlipEvent &event) override
	{
		pollfd p{fd_, POLLIN, 0};
		int ret;
		do {
			ret = ::poll(&p, 1, timeoutMs);
		} while (ret < 0 && errno == EINTR);
		if (ret < 0)
			return -errno;
		if (ret == 0)
			return -ETIMEDOUT;
		if (p.revents & (POLLERR | POLLHUP | POLLNVAL))
			return -ENODEV;
		drmEventContext ctx{};
		ctx.version = 2;
		ctx.page_flip_handler = &LibdrmBackend::onFlip;
		got_ = false;
		current_ = &event;
		if (drmHandleEvent(fd_, &ctx) < 0)
			return errno ? -errno : -EIO;
		current_ = nullptr;
		return got_ ? 0 : -ETIMEDOUT;
	}

	int64_t nowNs() override { return monotonicNowNs(); }

private:
	static void onFlip(int, unsigned int sequence, unsigned int sec, unsigned int usec, void *data)
	{
		auto *self = static_cast<LibdrmBackend *>(data);
		if (!self || !self->current_)
			return;
		self->current_->userData = self->pendingUserData_;
		self->current_->sequence = sequence;
		self->current_->timestampNs = int64_t(sec) * kNsPerS + int64_t(usec) * kNsPerUs;
		self->got_ = true;
	}

	int fd_ = -1;
	bool monotonic_ = false;
	drmModeCrtc *saved_ = nullptr;
	std::vector<std::pair<uint32_t, std::vector<drmModeModeInfo>>> raw_;
	DrmFlipEvent *current_ = nullptr;
	uint64_t pendingUserData_ = 0;
	bool got_ = false;
};

} // namespace

std::unique_ptr<DrmBackend> makeLibdrmBackend()
{
	return std::make_unique<LibdrmBackend>();
}

Result<std::vector<DrmCardInfo>> listDrmCards()
{
	using R = Result<std::vector<DrmCardInfo>>;
	std::vector<std::string> paths;
	std::error_code ec;
	for (const auto &e : std::filesystem::directory_iterator("/dev/dri", ec)) {
		const std::string name = e.path().filename().string();
		if (name.rfind("card", 0) == 0)
			paths.push_back(e.path().string());
	}
	if (ec)
		return R::failure(-ENOENT, "no /dev/dri (no DRM driver loaded: vc4-kms-v3d overlay?)");
	std::sort(paths.begin(), paths.end());
	if (paths.empty())
		return R::failure(-ENOENT, "no /dev/dri/card*");
	std::vector<DrmCardInfo> cards;
	for (const auto &path : paths) {
		DrmCardInfo info;
		info.path = path;
		int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
		if (fd < 0) {
			info.error = errorName(-errno);
			cards.push_back(std::move(info));
			continue;
		}
		if (drmVersion *v = drmGetVersion(fd)) {
			info.driver = v->name ? v->name : "";
			drmFreeVersion(v);
		}
		if (int ret = readConnectors(fd, info.connectors, nullptr); ret < 0)
			info.error = "no KMS (" + errorName(ret) + "): a render-only node?";
		::close(fd);
		cards.push_back(std::move(info));
	}
	logger()->debug("{} DRM cards", cards.size());
	return cards;
}

} // namespace relicscan::drivers
