#include "fake_drm_uapi.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <climits>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fcntl.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <drm_fourcc.h>

namespace relicscan::drivers::test {

namespace {

constexpr size_t kMaxFd = 4096;
constexpr uint32_t kEventSpace = 4096; // bytes of unread events a file may have (the kernel's)
constexpr uint32_t kMaxWidth = 4096, kMaxHeight = 4096;

int64_t clockNs(clockid_t id)
{
	timespec ts{};
	clock_gettime(id, &ts);
	return int64_t(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

int64_t nowNs()
{
	return clockNs(CLOCK_MONOTONIC);
}

int64_t periodNs(const drm_mode_modeinfo &m)
{
	if (!m.clock || !m.htotal || !m.vtotal)
		return 16'666'667;
	int64_t p = int64_t(m.htotal) * m.vtotal * 1'000'000 / m.clock;
	if (m.flags & DRM_MODE_FLAG_INTERLACE)
		p /= 2;
	return p;
}

/* The kernel's drm_mode_validate_basic(), the part a user mode can get wrong. */
bool timingsValid(const drm_mode_modeinfo &m)
{
	return m.clock > 0 && m.clock <= INT_MAX && m.hdisplay > 0 && m.hdisplay <= m.hsync_start &&
	       m.hsync_start <= m.hsync_end && m.hsync_end <= m.htotal && m.vdisplay > 0 &&
	       m.vdisplay <= m.vsync_start && m.vsync_start <= m.vsync_end && m.vsync_end <= m.vtotal;
}

uint32_t cppOf(uint32_t format)
{
	switch (format) {
	case DRM_FORMAT_XRGB8888:
	case DRM_FORMAT_ARGB8888:
	case DRM_FORMAT_XBGR8888:
		return 4;
	case DRM_FORMAT_RGB888:
		return 3;
	case DRM_FORMAT_RGB565:
		return 2;
	default:
		return 0; // not a format this card scans out
	}
}

/* drm_driver_legacy_fb_format(). */
uint32_t legacyFormat(uint32_t bpp, uint32_t depth)
{
	if (bpp == 32 && depth == 24)
		return DRM_FORMAT_XRGB8888;
	if (bpp == 32 && depth == 32)
		return DRM_FORMAT_ARGB8888;
	if (bpp == 24 && depth == 24)
		return DRM_FORMAT_RGB888;
	if (bpp == 16 && depth == 16)
		return DRM_FORMAT_RGB565;
	return 0;
}

/* drm_copy_field(): copies what fits, reports the whole length. */
void copyField(char *buf, __kernel_size_t *len, const std::string &value)
{
	const size_t n = std::min<size_t>(value.size(), *len);
	*len = value.size();
	if (n && buf)
		std::memcpy(buf, value.data(), n);
}

template <typename T> void copyIds(uint64_t ptr, uint32_t &count, const std::vector<T> &ids)
{
	auto *out = reinterpret_cast<T *>(uintptr_t(ptr));
	for (size_t i = 0; i < ids.size() && i < count; ++i)
		out[i] = ids[i];
	count = uint32_t(ids.size());
}

int rawOpen(const char *path, int flags, int mode = 0)
{
	return int(syscall(SYS_openat, AT_FDCWD, path, flags, mode));
}

const char *ioctlName(unsigned long r)
{
	switch (r) {
	case DRM_IOCTL_VERSION: return "VERSION";
	case DRM_IOCTL_GET_CAP: return "GET_CAP";
	case DRM_IOCTL_SET_CLIENT_CAP: return "SET_CLIENT_CAP";
	case DRM_IOCTL_SET_MASTER: return "SET_MASTER";
	case DRM_IOCTL_DROP_MASTER: return "DROP_MASTER";
	case DRM_IOCTL_AUTH_MAGIC: return "AUTH_MAGIC";
	case DRM_IOCTL_MODE_GETRESOURCES: return "GETRESOURCES";
	case DRM_IOCTL_MODE_GETCONNECTOR: return "GETCONNECTOR";
	case DRM_IOCTL_MODE_GETENCODER: return "GETENCODER";
	case DRM_IOCTL_MODE_GETCRTC: return "GETCRTC";
	case DRM_IOCTL_MODE_SETCRTC: return "SETCRTC";
	case DRM_IOCTL_MODE_CREATE_DUMB: return "CREATE_DUMB";
	case DRM_IOCTL_MODE_MAP_DUMB: return "MAP_DUMB";
	case DRM_IOCTL_MODE_DESTROY_DUMB: return "DESTROY_DUMB";
	case DRM_IOCTL_MODE_ADDFB: return "ADDFB";
	case DRM_IOCTL_MODE_ADDFB2: return "ADDFB2";
	case DRM_IOCTL_MODE_RMFB: return "RMFB";
	case DRM_IOCTL_MODE_PAGE_FLIP: return "PAGE_FLIP";
	default: return nullptr;
	}
}

} // namespace

struct FakeDrmUapi::Buffer {
	File *owner = nullptr; // nullptr: the kernel's (the console's)
	uint32_t handle = 0;
	uint32_t width = 0, height = 0, bpp = 0, pitch = 0;
	uint64_t size = 0;
	uint64_t offset = 0; // MAP_DUMB's, 0 until asked
	int memfd = -1;
	bool handleAlive = true;
	int fbRefs = 0;
	int mapRefs = 0;
};

struct FakeDrmUapi::Fb {
	uint32_t id = 0;
	File *owner = nullptr;
	Buffer *buffer = nullptr;
	uint32_t width = 0, height = 0, format = 0, pitch = 0, offset = 0;
};

struct FakeDrmUapi::File {
	Card *card = nullptr;
	int writeFd = -1;
	bool wasMaster = false;
	uint32_t nextHandle = 1;
	std::vector<Buffer *> handles;
	std::vector<Fb *> fbs;
};

struct FakeDrmUapi::Card {
	CardSpec spec;
	bool removed = false;
	bool vblanks = true;
	bool denied = false;
	File *master = nullptr;
	bool externalMaster = false;
	uint32_t nextId = 1;
	std::vector<uint32_t> crtcIds, encoderIds, connectorIds;
	std::vector<uint32_t> encoderCrtc; // per connector's encoder: the CRTC id it drives (0: none)
	struct Crtc {
		CrtcState state;
		int64_t epochNs = 0; // vblank k at epoch + k period
		uint32_t sequenceBase = 1000;
		bool pending = false;
		uint32_t pendingFb = 0;
		uint64_t userData = 0;
		File *eventTo = nullptr;
		int64_t dueNs = 0; // 0: not scheduled (vblanks stopped)
		size_t flipIndex = 0;
	};
	std::vector<Crtc> crtcs;
	std::vector<Fb *> fbs;
	std::vector<Buffer *> buffers;
	uint32_t consoleFb = 0;
	std::vector<Flip> flips;
	std::vector<std::string> calls;

	Crtc *crtcOf(uint32_t id)
	{
		for (auto &c : crtcs)
			if (c.state.id == id)
				return &c;
		return nullptr;
	}
	int connectorIndex(uint32_t id) const
	{
		for (size_t i = 0; i < connectorIds.size(); ++i)
			if (connectorIds[i] == id)
				return int(i);
		return -1;
	}
	int crtcIndex(uint32_t id) const
	{
		for (size_t i = 0; i < crtcIds.size(); ++i)
			if (crtcIds[i] == id)
				return int(i);
		return -1;
	}
	Fb *fbOf(uint32_t id)
	{
		for (Fb *f : fbs)
			if (f->id == id)
				return f;
		return nullptr;
	}
	int64_t nextVblank(const Crtc &c, int64_t t, uint32_t *sequence) const
	{
		const int64_t p = periodNs(c.state.mode);
		const int64_t k = (t - c.epochNs) / p + 1;
		if (sequence)
			*sequence = c.sequenceBase + uint32_t(k);
		return c.epochNs + k * p;
	}
	void freeIfUnused(Buffer *b)
	{
		if (b->handleAlive || b->fbRefs > 0 || b->mapRefs > 0)
			return;
		if (b->memfd >= 0)
			syscall(SYS_close, b->memfd);
		buffers.erase(std::remove(buffers.begin(), buffers.end(), b), buffers.end());
		delete b;
	}
	/* The kernel's drm_framebuffer_remove(): CRTCs scanning it out are turned off. */
	void removeFb(Fb *fb)
	{
		for (auto &c : crtcs)
			if (c.state.fbId == fb->id) {
				c.state.fbId = 0;
				c.state.modeValid = false;
				c.state.connectors.clear();
				c.pending = false;
			}
		fbs.erase(std::remove(fbs.begin(), fbs.end(), fb), fbs.end());
		if (fb->owner) {
			auto &own = fb->owner->fbs;
			own.erase(std::remove(own.begin(), own.end(), fb), own.end());
		}
		--fb->buffer->fbRefs;
		freeIfUnused(fb->buffer);
		delete fb;
	}
};

uint32_t FakeDrmUapi::Scanout::pixel(uint32_t x, uint32_t y) const
{
	uint32_t v;
	std::memcpy(&v, bytes.data() + size_t(y) * pitch + size_t(x) * 4, 4);
	return v;
}

drm_mode_modeinfo makeMode(uint16_t w, uint16_t h, uint32_t clockKHz, uint16_t htotal, uint16_t vtotal,
			   bool preferred, uint32_t flags)
{
	drm_mode_modeinfo m{};
	m.clock = clockKHz;
	m.hdisplay = w;
	m.hsync_start = uint16_t(w + (htotal - w) / 4);
	m.hsync_end = uint16_t(m.hsync_start + (htotal - w) / 4);
	m.htotal = htotal;
	m.vdisplay = h;
	m.vsync_start = uint16_t(h + (vtotal - h) / 4);
	m.vsync_end = uint16_t(m.vsync_start + (vtotal - h) / 4);
	m.vtotal = vtotal;
	m.flags = flags;
	m.type = DRM_MODE_TYPE_DRIVER | (preferred ? DRM_MODE_TYPE_PREFERRED : 0);
	m.vrefresh = uint32_t(double(clockKHz) * 1000.0 / (double(htotal) * vtotal) + 0.5);
	std::snprintf(m.name, sizeof(m.name), "%ux%u%s", w, h, (flags & DRM_MODE_FLAG_INTERLACE) ? "i" : "");
	return m;
}

FakeDrmUapi::FakeDrmUapi() : files_(kMaxFd, nullptr) {}

FakeDrmUapi &FakeDrmUapi::instance()
{
	static FakeDrmUapi *f = new FakeDrmUapi; // never destroyed: the shim may call it at exit
	return *f;
}

void FakeDrmUapi::reset()
{
	std::lock_guard lock(mutex_);
	for (Card *c : cards_) {
		c->removed = true; // kept: open files still point at it
		const std::string path = dirPath_ + "/" + c->spec.name;
		syscall(SYS_unlinkat, AT_FDCWD, path.c_str(), 0);
	}
	retired_.insert(retired_.end(), cards_.begin(), cards_.end());
	cards_.clear();
	unknown_.clear();
	busyFlips = 0;
	beforeIoctl = nullptr;
	leftAtClose_ = 0;
	active_ = false;
}

int FakeDrmUapi::addCard(const CardSpec &spec)
{
	std::lock_guard lock(mutex_);
	if (dirPath_.empty()) {
		char tmpl[] = "/tmp/relicscan-fake-dri-XXXXXX";
		if (mkdtemp(tmpl))
			dirPath_ = tmpl;
	}
	const std::string node = dirPath_ + "/" + spec.name;
	const int nfd = rawOpen(node.c_str(), O_CREAT | O_WRONLY | O_CLOEXEC, 0600);
	if (nfd >= 0)
		syscall(SYS_close, nfd);

	auto *c = new Card;
	c->spec = spec;
	for (int i = 0; i < spec.crtcs; ++i) {
		c->crtcIds.push_back(c->nextId++);
		Card::Crtc crtc;
		crtc.state.id = c->crtcIds.back();
		crtc.epochNs = nowNs();
		c->crtcs.push_back(crtc);
	}
	for (size_t i = 0; i < spec.connectors.size(); ++i)
		c->encoderIds.push_back(c->nextId++);
	for (size_t i = 0; i < spec.connectors.size(); ++i)
		c->connectorIds.push_back(c->nextId++);
	c->encoderCrtc.assign(spec.connectors.size(), 0);
	c->nextId = 100; // framebuffers
	for (size_t i = 0; i < spec.connectors.size(); ++i) {
		const ConnectorSpec &s = spec.connectors[i];
		if (s.currentCrtc < 0 || s.currentCrtc >= spec.crtcs || s.modes.empty())
			continue;
		/* The console's framebuffer (fbcon), a mid blue, on the CRTC driving the connector. */
		const drm_mode_modeinfo &m = s.modes.front();
		auto *b = new Buffer;
		b->width = m.hdisplay;
		b->height = m.vdisplay;
		b->bpp = 32;
		b->pitch = m.hdisplay * 4;
		b->size = uint64_t(b->pitch) * b->height;
		b->memfd = int(memfd_create("console-fb", MFD_CLOEXEC));
		b->handleAlive = false;
		(void)!ftruncate(b->memfd, off_t(b->size));
		if (void *p = reinterpret_cast<void *>(
			    syscall(SYS_mmap, nullptr, b->size, PROT_READ | PROT_WRITE, MAP_SHARED, b->memfd, 0));
		    p != MAP_FAILED) {
			std::fill_n(static_cast<uint32_t *>(p), b->size / 4, 0x00336699u);
			syscall(SYS_munmap, p, b->size);
		}
		auto *fb = new Fb{c->nextId++, nullptr, b, b->width, b->height, DRM_FORMAT_XRGB8888, b->pitch, 0};
		b->fbRefs = 1;
		c->buffers.push_back(b);
		c->fbs.push_back(fb);
		c->consoleFb = fb->id;
		Card::Crtc &crtc = c->crtcs[size_t(s.currentCrtc)];
		crtc.state.fbId = fb->id;
		crtc.state.modeValid = true;
		crtc.state.mode = m;
		crtc.state.connectors = {c->connectorIds[i]};
		c->encoderCrtc[i] = crtc.state.id;
	}
	cards_.push_back(c);
	active_ = true;
	if (!vblankThread_.joinable())
		vblankThread_ = std::thread([this] { vblankLoop(); });
	return int(cards_.size()) - 1;
}

uint32_t FakeDrmUapi::connectorId(int card, int index) const
{
	std::lock_guard lock(mutex_);
	return cards_.at(size_t(card))->connectorIds.at(size_t(index));
}

uint32_t FakeDrmUapi::crtcId(int card, int index) const
{
	std::lock_guard lock(mutex_);
	return cards_.at(size_t(card))->crtcIds.at(size_t(index));
}

uint32_t FakeDrmUapi::consoleFb(int card) const
{
	std::lock_guard lock(mutex_);
	return cards_.at(size_t(card))->consoleFb;
}

FakeDrmUapi::CrtcState FakeDrmUapi::crtc(int card, uint32_t id) const
{
	std::lock_guard lock(mutex_);
	const auto *c = cards_.at(size_t(card))->crtcOf(id);
	return c ? c->state : CrtcState{};
}

FakeDrmUapi::Scanout FakeDrmUapi::scanout(int card, uint32_t id) const
{
	std::lock_guard lock(mutex_);
	Card *c = cards_.at(size_t(card));
	Scanout s;
	const auto *crtc = c->crtcOf(id);
	if (!crtc || !crtc->state.fbId)
		return s;
	const Fb *fb = c->fbOf(crtc->state.fbId);
	if (!fb)
		return s;
	s.fbId = fb->id;
	s.width = fb->width;
	s.height = fb->height;
	s.pitch = fb->pitch;
	s.format = fb->format;
	s.bytes.resize(size_t(fb->pitch) * fb->height);
	(void)!pread(fb->buffer->memfd, s.bytes.data(), s.bytes.size(), off_t(fb->offset));
	return s;
}

std::vector<FakeDrmUapi::Flip> FakeDrmUapi::flips(int card) const
{
	std::lock_guard lock(mutex_);
	return cards_.at(size_t(card))->flips;
}

std::vector<std::string> FakeDrmUapi::calls(int card) const
{
	std::lock_guard lock(mutex_);
	return cards_.at(size_t(card))->calls;
}

std::vector<std::string> FakeDrmUapi::unknownIoctls() const
{
	std::lock_guard lock(mutex_);
	return unknown_;
}

void FakeDrmUapi::setVblanks(int card, bool running)
{
	std::lock_guard lock(mutex_);
	Card *c = cards_.at(size_t(card));
	c->vblanks = running;
	const int64_t t = nowNs();
	for (auto &crtc : c->crtcs) {
		if (running) {
			crtc.epochNs = t; // the display syncs again
			if (crtc.pending)
				crtc.dueNs = c->nextVblank(crtc, t, nullptr);
		} else {
			crtc.dueNs = 0;
		}
	}
	wake_.notify_all();
}

void FakeDrmUapi::giveMasterAway(int card)
{
	std::lock_guard lock(mutex_);
	Card *c = cards_.at(size_t(card));
	c->master = nullptr;
	c->externalMaster = true;
}

void FakeDrmUapi::setPermissionDenied(int card, bool denied)
{
	std::lock_guard lock(mutex_);
	cards_.at(size_t(card))->denied = denied;
}

int FakeDrmUapi::openFiles() const
{
	std::lock_guard lock(mutex_);
	return int(std::count_if(files_.begin(), files_.end(), [](File *f) { return f != nullptr; }));
}

int FakeDrmUapi::liveDumbBuffers() const
{
	std::lock_guard lock(mutex_);
	int n = 0;
	for (const Card *c : cards_)
		n += int(std::count_if(c->buffers.begin(), c->buffers.end(),
				       [](const Buffer *b) { return b->owner && b->handleAlive; }));
	return n;
}

int FakeDrmUapi::liveClientFbs() const
{
	std::lock_guard lock(mutex_);
	int n = 0;
	for (const Card *c : cards_)
		n += int(std::count_if(c->fbs.begin(), c->fbs.end(), [](const Fb *f) { return f->owner != nullptr; }));
	return n;
}

int FakeDrmUapi::liveMappings() const
{
	std::lock_guard lock(mutex_);
	return int(mappings_.size());
}

void FakeDrmUapi::vblankLoop()
{
	std::unique_lock lock(mutex_);
	for (;;) {
		int64_t next = INT64_MAX;
		const int64_t t = nowNs();
		for (Card *c : cards_) {
			if (!c->vblanks)
				continue;
			for (auto &crtc : c->crtcs) {
				if (!crtc.pending || !crtc.dueNs)
					continue;
				if (crtc.dueNs > t) {
					next = std::min(next, crtc.dueNs);
					continue;
				}
				/* The flip lands: the CRTC scans the new buffer out, the event is sent. */
				uint32_t sequence = 0;
				const int64_t vblank = c->nextVblank(crtc, crtc.dueNs - 1, &sequence);
				crtc.pending = false;
				crtc.state.fbId = crtc.pendingFb;
				Flip &f = c->flips[crtc.flipIndex];
				f.vblankNs = vblank;
				f.sequence = sequence;
				f.eventNs = nowNs();
				if (crtc.eventTo && crtc.eventTo->writeFd >= 0) {
					drm_event_vblank e{};
					e.base.type = DRM_EVENT_FLIP_COMPLETE;
					e.base.length = sizeof(e);
					e.user_data = crtc.userData;
					/* An old kernel without monotonic timestamps stamps wall-clock time. */
					const int64_t stamp =
						c->spec.monotonic ? vblank : vblank - nowNs() + clockNs(CLOCK_REALTIME);
					e.tv_sec = uint32_t(stamp / 1'000'000'000);
					e.tv_usec = uint32_t(stamp % 1'000'000'000 / 1000);
					e.sequence = sequence;
					e.crtc_id = crtc.state.id;
					(void)!::write(crtc.eventTo->writeFd, &e, sizeof(e));
				}
				crtc.eventTo = nullptr;
			}
		}
		if (next == INT64_MAX)
			wake_.wait(lock);
		else
			wake_.wait_for(lock, std::chrono::nanoseconds(next - nowNs()));
	}
}

FakeDrmUapi::Card *FakeDrmUapi::cardOfPath(const char *path) const
{
	if (!path || std::strncmp(path, "/dev/dri/", 9) != 0)
		return nullptr;
	for (Card *c : cards_)
		if (c->spec.name == path + 9)
			return c;
	return nullptr;
}

bool FakeDrmUapi::open(const char *path, int &ret)
{
	if (!active_.load())
		return false;
	std::lock_guard lock(mutex_);
	Card *c = cardOfPath(path);
	if (!c)
		return false;
	if (c->denied) {
		errno = EACCES;
		ret = -1;
		return true;
	}
	int p[2];
	if (pipe2(p, O_CLOEXEC) < 0 || size_t(p[0]) >= kMaxFd) {
		errno = EMFILE;
		ret = -1;
		return true;
	}
	fcntl(p[1], F_SETFL, O_NONBLOCK);
	auto *f = new File;
	f->card = c;
	f->writeFd = p[1];
	/* drm_master_open(): the first opener becomes master when nobody is. */
	if (!c->master && !c->externalMaster && c->spec.modeset) {
		c->master = f;
		f->wasMaster = true;
	}
	files_[size_t(p[0])] = f;
	ret = p[0];
	return true;
}

bool FakeDrmUapi::openDir(const char *path, int flags, int &ret)
{
	if (!active_.load() || !path || (std::strcmp(path, "/dev/dri") != 0 && std::strcmp(path, "/dev/dri/") != 0))
		return false;
	std::string dir;
	{
		std::lock_guard lock(mutex_);
		dir = dirPath_;
	}
	ret = rawOpen(dir.c_str(), flags);
	return true;
}

bool FakeDrmUapi::close(int fd, int &ret)
{
	if (fd < 0 || size_t(fd) >= kMaxFd)
		return false;
	std::lock_guard lock(mutex_);
	File *f = files_[size_t(fd)];
	if (!f)
		return false;
	files_[size_t(fd)] = nullptr;
	Card *c = f->card;
	if (c->master == f)
		c->master = nullptr;
	/* drm_file_free(): the file's framebuffers are removed (CRTCs showing them go off), its
	 * handles dropped, its pending events discarded. */
	leftAtClose_ += int(f->fbs.size());
	for (Fb *fb : std::vector<Fb *>(f->fbs))
		c->removeFb(fb);
	for (Buffer *b : f->handles)
		if (b->handleAlive) {
			++leftAtClose_;
			b->handleAlive = false;
			c->freeIfUnused(b);
		}
	for (auto &crtc : c->crtcs)
		if (crtc.eventTo == f)
			crtc.eventTo = nullptr;
	syscall(SYS_close, f->writeFd);
	delete f;
	ret = int(syscall(SYS_close, fd));
	return true;
}

bool FakeDrmUapi::mmap(void *addr, size_t len, int prot, int flags, int fd, int64_t offset, void *&ret)
{
	if (fd < 0 || size_t(fd) >= kMaxFd)
		return false;
	std::lock_guard lock(mutex_);
	File *f = files_[size_t(fd)];
	if (!f)
		return false;
	ret = MAP_FAILED;
	Buffer *b = nullptr;
	for (Buffer *x : f->card->buffers)
		if (x->offset && x->offset == uint64_t(offset))
			b = x;
	if (!b || len > ((b->size + 4095) & ~uint64_t(4095))) {
		errno = EINVAL;
		return true;
	}
	if (b->owner != f) {
		errno = EACCES; // drm_vma_node_is_allowed()
		return true;
	}
	void *p = reinterpret_cast<void *>(syscall(SYS_mmap, addr, len, prot, flags, b->memfd, 0));
	if (p == MAP_FAILED)
		return true;
	++b->mapRefs;
	mappings_.push_back({p, b});
	ret = p;
	return true;
}

void FakeDrmUapi::munmap(void *addr, size_t)
{
	std::lock_guard lock(mutex_);
	for (auto it = mappings_.begin(); it != mappings_.end(); ++it)
		if (it->first == addr) {
			Buffer *b = it->second;
			mappings_.erase(it);
			--b->mapRefs;
			if (b->owner)
				b->owner->card->freeIfUnused(b);
			return;
		}
}

bool FakeDrmUapi::ioctl(int fd, unsigned long request, void *arg, int &ret)
{
	if (fd < 0 || size_t(fd) >= kMaxFd)
		return false;
	{
		std::lock_guard lock(mutex_);
		if (!files_[size_t(fd)])
			return false;
	}
	const char *known = ioctlName(request);
	const std::string name = known ? known : "0x" + [&] {
		char b[20];
		std::snprintf(b, sizeof(b), "%lx", request);
		return std::string(b);
	}();
	if (auto hook = beforeIoctl)
		hook(name);
	std::lock_guard lock(mutex_);
	File *f = files_[size_t(fd)];
	if (!f)
		return false;
	Card &c = *f->card;
	int err = 0;
	if (c.removed)
		err = ENODEV;
	else {
		c.calls.push_back(name);
		if (!known) {
			unknown_.push_back(name);
			err = EINVAL;
		} else {
			err = handleLocked(*f, c, request, arg, name);
		}
	}
	ret = err ? -1 : 0;
	if (err)
		errno = err;
	wake_.notify_all();
	return true;
}

int FakeDrmUapi::handleLocked(File &f, Card &c, unsigned long request, void *arg, const std::string &)
{
	const bool isMaster = c.master == &f;
	switch (request) {
	case DRM_IOCTL_VERSION: {
		auto *v = static_cast<drm_version *>(arg);
		v->version_major = 1;
		v->version_minor = 0;
		v->version_patchlevel = 0;
		copyField(v->name, &v->name_len, c.spec.driver);
		copyField(v->date, &v->date_len, "20140616");
		copyField(v->desc, &v->desc_len, "fake " + c.spec.driver + " card");
		return 0;
	}
	case DRM_IOCTL_GET_CAP: {
		auto *cap = static_cast<drm_get_cap *>(arg);
		cap->value = 0;
		if (cap->capability == DRM_CAP_TIMESTAMP_MONOTONIC) {
			cap->value = c.spec.monotonic;
			return 0;
		}
		if (!c.spec.modeset)
			return EOPNOTSUPP; // only some caps make sense without KMS
		switch (cap->capability) {
		case DRM_CAP_DUMB_BUFFER:
		case DRM_CAP_VBLANK_HIGH_CRTC:
		case DRM_CAP_CRTC_IN_VBLANK_EVENT:
			cap->value = 1;
			return 0;
		case DRM_CAP_DUMB_PREFERRED_DEPTH:
			cap->value = 24;
			return 0;
		case DRM_CAP_DUMB_PREFER_SHADOW:
		case DRM_CAP_ASYNC_PAGE_FLIP:
		case DRM_CAP_PAGE_FLIP_TARGET:
		case DRM_CAP_ADDFB2_MODIFIERS:
			return 0;
		default:
			return EINVAL;
		}
	}
	case DRM_IOCTL_SET_CLIENT_CAP: {
		auto *cap = static_cast<drm_set_client_cap *>(arg);
		switch (cap->capability) {
		case DRM_CLIENT_CAP_STEREO_3D:
		case DRM_CLIENT_CAP_UNIVERSAL_PLANES:
			return cap->value > 1 ? EINVAL : 0;
		case DRM_CLIENT_CAP_ATOMIC:
			return c.spec.modeset ? (cap->value > 2 ? EINVAL : 0) : EOPNOTSUPP;
		default:
			return EINVAL;
		}
	}
	case DRM_IOCTL_SET_MASTER:
		/* drm_setmaster_ioctl(): a file that never was master needs CAP_SYS_ADMIN (not ours). */
		if (!f.wasMaster)
			return EACCES;
		if (isMaster)
			return 0;
		if (c.master || c.externalMaster)
			return EBUSY;
		c.master = &f;
		return 0;
	case DRM_IOCTL_DROP_MASTER:
		if (!f.wasMaster)
			return EACCES;
		if (!isMaster)
			return EINVAL;
		c.master = nullptr;
		return 0;
	case DRM_IOCTL_AUTH_MAGIC:
		if (!isMaster)
			return EACCES; // a DRM_MASTER ioctl
		return EINVAL;         // magic 0 is never a client's
	default:
		break;
	}

	if (!c.spec.modeset)
		return EOPNOTSUPP; // every mode ioctl on a render-only card
	switch (request) {
	case DRM_IOCTL_MODE_GETRESOURCES: {
		auto *r = static_cast<drm_mode_card_res *>(arg);
		std::vector<uint32_t> fbIds;
		for (const Fb *fb : f.fbs)
			fbIds.push_back(fb->id);
		copyIds(r->fb_id_ptr, r->count_fbs, fbIds);
		copyIds(r->crtc_id_ptr, r->count_crtcs, c.crtcIds);
		copyIds(r->encoder_id_ptr, r->count_encoders, c.encoderIds);
		copyIds(r->connector_id_ptr, r->count_connectors, c.connectorIds);
		r->min_width = 1;
		r->max_width = kMaxWidth;
		r->min_height = 1;
		r->max_height = kMaxHeight;
		return 0;
	}
	case DRM_IOCTL_MODE_GETCONNECTOR: {
		auto *g = static_cast<drm_mode_get_connector *>(arg);
		const int i = c.connectorIndex(g->connector_id);
		if (i < 0)
			return ENOENT;
		const ConnectorSpec &s = c.spec.connectors[size_t(i)];
		copyIds(g->encoders_ptr, g->count_encoders, std::vector<uint32_t>{c.encoderIds[size_t(i)]});
		g->connector_type = s.type;
		g->connector_type_id = s.typeId;
		g->connection = s.connection;
		g->mm_width = s.connection == kConnected ? 1600 : 0;
		g->mm_height = s.connection == kConnected ? 900 : 0;
		g->subpixel = 1 /* unknown */;
		/* The probe prunes a disconnected connector's modes. */
		const std::vector<drm_mode_modeinfo> none;
		const auto &modes = s.connection == kDisconnected ? none : s.modes;
		if (g->count_modes >= modes.size() && !modes.empty())
			std::memcpy(reinterpret_cast<void *>(uintptr_t(g->modes_ptr)), modes.data(),
				    modes.size() * sizeof(drm_mode_modeinfo));
		g->count_modes = uint32_t(modes.size());
		g->encoder_id = c.encoderCrtc[size_t(i)] ? c.encoderIds[size_t(i)] : 0;
		/* Two properties (EDID, DPMS), copied as far as the caller has room. */
		const uint32_t props[2] = {1, 2};
		const uint64_t values[2] = {0, 0};
		for (uint32_t k = 0; k < 2 && k < g->count_props; ++k) {
			reinterpret_cast<uint32_t *>(uintptr_t(g->props_ptr))[k] = props[k];
			reinterpret_cast<uint64_t *>(uintptr_t(g->prop_values_ptr))[k] = values[k];
		}
		g->count_props = 2;
		return 0;
	}
	case DRM_IOCTL_MODE_GETENCODER: {
		auto *e = static_cast<drm_mode_get_encoder *>(arg);
		size_t i = 0;
		while (i < c.encoderIds.size() && c.encoderIds[i] != e->encoder_id)
			++i;
		if (i == c.encoderIds.size())
			return ENOENT;
		e->encoder_type = DRM_MODE_ENCODER_TMDS;
		e->crtc_id = c.encoderCrtc[i];
		e->possible_crtcs = c.spec.connectors[i].possibleCrtcs & ((1u << c.crtcIds.size()) - 1);
		e->possible_clones = 0;
		return 0;
	}
	case DRM_IOCTL_MODE_GETCRTC: {
		auto *g = static_cast<drm_mode_crtc *>(arg);
		auto *crtc = c.crtcOf(g->crtc_id);
		if (!crtc)
			return ENOENT;
		g->x = g->y = 0;
		g->gamma_size = 256;
		g->fb_id = crtc->state.fbId;
		g->mode_valid = crtc->state.modeValid;
		g->mode = crtc->state.modeValid ? crtc->state.mode : drm_mode_modeinfo{};
		return 0;
	}
	case DRM_IOCTL_MODE_SETCRTC: {
		auto *s = static_cast<drm_mode_crtc *>(arg);
		if (!isMaster)
			return EACCES;
		if ((s->x & 0xffff0000) || (s->y & 0xffff0000))
			return ERANGE;
		auto *crtc = c.crtcOf(s->crtc_id);
		if (!crtc)
			return ENOENT;
		Fb *fb = nullptr;
		if (s->mode_valid) {
			fb = s->fb_id == uint32_t(-1) ? c.fbOf(crtc->state.fbId) : c.fbOf(s->fb_id);
			if (!fb)
				return s->fb_id == uint32_t(-1) ? EINVAL : ENOENT;
			if (!timingsValid(s->mode))
				return EINVAL;
			if (fb->format != DRM_FORMAT_XRGB8888 && fb->format != DRM_FORMAT_ARGB8888 &&
			    fb->format != DRM_FORMAT_RGB565)
				return EINVAL;
			if (s->mode.hdisplay > fb->width || s->x > fb->width - s->mode.hdisplay ||
			    s->mode.vdisplay > fb->height || s->y > fb->height - s->mode.vdisplay)
				return ENOSPC; // drm_crtc_check_viewport()
		}
		if (s->count_connectors == 0 && s->mode_valid)
			return EINVAL;
		if (s->count_connectors > 0 && !fb)
			return EINVAL;
		if (s->count_connectors > c.connectorIds.size())
			return EINVAL;
		std::vector<uint32_t> conns;
		for (uint32_t k = 0; k < s->count_connectors; ++k) {
			const uint32_t id = reinterpret_cast<const uint32_t *>(uintptr_t(s->set_connectors_ptr))[k];
			const int i = c.connectorIndex(id);
			if (i < 0)
				return ENOENT;
			/* The atomic check: the connector's encoder must be able to use this CRTC. */
			if (!(c.spec.connectors[size_t(i)].possibleCrtcs & (1u << c.crtcIndex(s->crtc_id))))
				return EINVAL;
			conns.push_back(id);
		}
		for (size_t i = 0; i < c.encoderCrtc.size(); ++i)
			if (c.encoderCrtc[i] == crtc->state.id)
				c.encoderCrtc[i] = 0;
		for (uint32_t id : conns)
			c.encoderCrtc[size_t(c.connectorIndex(id))] = crtc->state.id;
		crtc->state.fbId = fb ? fb->id : 0;
		crtc->state.modeValid = s->mode_valid;
		crtc->state.mode = s->mode_valid ? s->mode : drm_mode_modeinfo{};
		crtc->state.connectors = conns;
		crtc->epochNs = nowNs();
		crtc->pending = false;
		return 0;
	}
	case DRM_IOCTL_MODE_CREATE_DUMB: {
		auto *d = static_cast<drm_mode_create_dumb *>(arg);
		if (!d->width || !d->height || !d->bpp || d->flags)
			return EINVAL;
		const uint64_t cpp = (d->bpp + 7) / 8;
		if (cpp * d->width > 0xffffffffu)
			return EINVAL;
		auto *b = new Buffer;
		b->owner = &f;
		b->handle = f.nextHandle++;
		b->width = d->width;
		b->height = d->height;
		b->bpp = d->bpp;
		const uint32_t a = c.spec.pitchAlign ? c.spec.pitchAlign : 1;
		b->pitch = uint32_t((cpp * d->width + a - 1) / a * a);
		b->size = (uint64_t(b->pitch) * d->height + 4095) & ~uint64_t(4095);
		b->memfd = int(memfd_create("dumb", MFD_CLOEXEC));
		if (b->memfd < 0 || ftruncate(b->memfd, off_t(b->size)) < 0) {
			delete b;
			return ENOMEM;
		}
		c.buffers.push_back(b);
		f.handles.push_back(b);
		d->handle = b->handle;
		d->pitch = b->pitch;
		d->size = b->size;
		return 0;
	}
	case DRM_IOCTL_MODE_MAP_DUMB: {
		auto *m = static_cast<drm_mode_map_dumb *>(arg);
		for (Buffer *b : f.handles)
			if (b->handleAlive && b->handle == m->handle) {
				/* A fake offset in the card's address space, page aligned, as the kernel's. */
				if (!b->offset)
					b->offset = (uint64_t(c.crtcIds.size() + 1) << 32) + (uint64_t(b->handle) << 24);
				m->offset = b->offset;
				return 0;
			}
		return ENOENT;
	}
	case DRM_IOCTL_MODE_DESTROY_DUMB: {
		auto *d = static_cast<drm_mode_destroy_dumb *>(arg);
		for (auto it = f.handles.begin(); it != f.handles.end(); ++it)
			if ((*it)->handleAlive && (*it)->handle == d->handle) {
				Buffer *b = *it;
				f.handles.erase(it);
				b->handleAlive = false;
				c.freeIfUnused(b);
				return 0;
			}
		return EINVAL; // drm_gem_handle_delete()
	}
	case DRM_IOCTL_MODE_ADDFB:
	case DRM_IOCTL_MODE_ADDFB2: {
		drm_mode_fb_cmd2 r{};
		if (request == DRM_IOCTL_MODE_ADDFB) {
			auto *o = static_cast<drm_mode_fb_cmd *>(arg);
			r.width = o->width;
			r.height = o->height;
			r.pixel_format = legacyFormat(o->bpp, o->depth);
			if (!r.pixel_format)
				return EINVAL;
			r.handles[0] = o->handle;
			r.pitches[0] = o->pitch;
		} else {
			r = *static_cast<drm_mode_fb_cmd2 *>(arg);
		}
		if (r.flags & ~uint32_t(DRM_MODE_FB_INTERLACED | DRM_MODE_FB_MODIFIERS))
			return EINVAL;
		if (r.width < 1 || r.width > kMaxWidth || r.height < 1 || r.height > kMaxHeight)
			return EINVAL;
		const uint32_t cpp = cppOf(r.pixel_format);
		if (!cpp)
			return EINVAL;
		if (!r.handles[0] || r.pitches[0] < r.width * cpp)
			return EINVAL;
		for (int k = 1; k < 4; ++k)
			if (r.handles[k])
				return EINVAL; // single-plane formats only
		Buffer *b = nullptr;
		for (Buffer *x : f.handles)
			if (x->handleAlive && x->handle == r.handles[0])
				b = x;
		if (!b)
			return ENOENT;
		if (b->size < uint64_t(r.height - 1) * r.pitches[0] + uint64_t(r.width) * cpp + r.offsets[0])
			return EINVAL; // drm_gem_fb_init_with_funcs(): the buffer is too small
		auto *fb = new Fb{c.nextId++, &f, b, r.width, r.height, r.pixel_format, r.pitches[0], r.offsets[0]};
		++b->fbRefs;
		c.fbs.push_back(fb);
		f.fbs.push_back(fb);
		if (request == DRM_IOCTL_MODE_ADDFB)
			static_cast<drm_mode_fb_cmd *>(arg)->fb_id = fb->id;
		else
			static_cast<drm_mode_fb_cmd2 *>(arg)->fb_id = fb->id;
		return 0;
	}
	case DRM_IOCTL_MODE_RMFB: {
		const uint32_t id = *static_cast<uint32_t *>(arg);
		Fb *fb = c.fbOf(id);
		if (!fb || fb->owner != &f)
			return ENOENT;
		c.removeFb(fb);
		return 0;
	}
	case DRM_IOCTL_MODE_PAGE_FLIP: {
		auto *p = static_cast<drm_mode_crtc_page_flip *>(arg);
		if (!isMaster)
			return EACCES;
		if (p->flags & ~uint32_t(DRM_MODE_PAGE_FLIP_FLAGS))
			return EINVAL;
		if (p->flags & DRM_MODE_PAGE_FLIP_ASYNC)
			return EINVAL; // no async flips on this card
		auto *crtc = c.crtcOf(p->crtc_id);
		if (!crtc)
			return ENOENT;
		if (p->reserved)
			return EINVAL;
		const Fb *old = c.fbOf(crtc->state.fbId);
		if (!old || !crtc->state.modeValid)
			return EBUSY; // the CRTC is off (a hotplug userspace has not seen yet)
		const Fb *fb = c.fbOf(p->fb_id);
		if (!fb)
			return ENOENT;
		if (crtc->state.mode.hdisplay > fb->width || crtc->state.mode.vdisplay > fb->height)
			return ENOSPC;
		if (old->format != fb->format)
			return EINVAL; // a flip may not change the format
		if (crtc->pending)
			return EBUSY; // one flip at a time per CRTC
		if (busyFlips > 0) {
			--busyFlips;
			return EBUSY; // the previous commit has not finished (nonblocking: not waited for)
		}
		if (p->flags & DRM_MODE_PAGE_FLIP_EVENT) {
			int unread = 0;
			syscall(SYS_ioctl, f.writeFd, FIONREAD, &unread);
			if (uint32_t(unread) + sizeof(drm_event_vblank) > kEventSpace)
				return ENOMEM; // drm_event_reserve_init(): the client does not read its events
		}
		const int64_t t = nowNs();
		crtc->pending = true;
		crtc->pendingFb = fb->id;
		crtc->userData = p->user_data;
		crtc->eventTo = (p->flags & DRM_MODE_PAGE_FLIP_EVENT) ? &f : nullptr;
		crtc->dueNs = c.vblanks ? c.nextVblank(*crtc, t, nullptr) : 0;
		crtc->flipIndex = c.flips.size();
		c.flips.push_back({crtc->state.id, fb->id, t, 0, 0, 0});
		return 0;
	}
	default:
		return EINVAL;
	}
}

} // namespace relicscan::drivers::test

using relicscan::drivers::test::FakeDrmUapi;

extern "C" {

int relicscanFakeDrmOpen(const char *path, int *ret)
{
	return FakeDrmUapi::instance().open(path, *ret);
}

int relicscanFakeDrmOpenDir(const char *path, int flags, int *ret)
{
	return FakeDrmUapi::instance().openDir(path, flags, *ret);
}

int relicscanFakeDrmClose(int fd, int *ret)
{
	return FakeDrmUapi::instance().close(fd, *ret);
}

int relicscanFakeDrmIoctl(int fd, unsigned long request, void *arg, int *ret)
{
	return FakeDrmUapi::instance().ioctl(fd, request, arg, *ret);
}

int relicscanFakeDrmMmap(void *addr, size_t len, int prot, int flags, int fd, long offset, void **ret)
{
	return FakeDrmUapi::instance().mmap(addr, len, prot, flags, fd, offset, *ret);
}

void relicscanFakeDrmMunmap(void *addr, size_t len)
{
	FakeDrmUapi::instance().munmap(addr, len);
}
}
