#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <drm.h>
#include <drm_mode.h>

namespace relicscan::drivers::test {

/*
 * A user-space fake of a DRM/KMS card as libdrm 2.4.114 drives it through the kernel's uAPI:
 * /dev/dri/<name> (open, and the directory listing), VERSION, GET_CAP, SET/DROP_MASTER,
 * AUTH_MAGIC, MODE_GETRESOURCES, GETCONNECTOR, GETENCODER, GETCRTC, SETCRTC, CREATE_DUMB,
 * MAP_DUMB, DESTROY_DUMB, ADDFB, ADDFB2, RMFB, PAGE_FLIP, SET_CLIENT_CAP, mmap of a dumb buffer
 * (a memfd: the test reads what the CRTC scans out), and flip events read from the card's fd (a
 * pipe: the real poll and read work on it) written at the vblank, on a vblank grid of the mode's
 * own refresh, with CLOCK_MONOTONIC timestamps.
 *
 * It fails where the kernel does: EACCES for a mode set or flip without DRM master (and the
 * first opener becomes master when nobody is, SET_MASTER while another client is master is
 * EBUSY), EOPNOTSUPP for KMS on a render-only card, ENOENT for unknown objects, EINVAL for bad
 * sizes, formats and timings, ENOSPC for a mode larger than its framebuffer, EBUSY for a flip
 * while one is pending or on a CRTC that is off. An ioctl it does not know is recorded
 * (unknownIoctls()) and fails with EINVAL, so a test notices libdrm asking for something the
 * fake does not model.
 */
/* The kernel's connector status (enum drm_connector_status), as GETCONNECTOR reports it. */
constexpr uint32_t kConnected = 1, kDisconnected = 2, kUnknownConnection = 3;

class FakeDrmUapi
{
public:
	struct ConnectorSpec {
		uint32_t type = DRM_MODE_CONNECTOR_HDMIA;
		uint32_t typeId = 1;
		uint32_t connection = kConnected;
		std::vector<drm_mode_modeinfo> modes;
		int currentCrtc = -1;            // index of the CRTC driving it at start (-1: none)
		uint32_t possibleCrtcs = 0x3;    // its encoder's, by CRTC index
	};
	struct CardSpec {
		std::string name = "card0"; // /dev/dri/<name>
		std::string driver = "vc4";
		bool modeset = true;   // false: a render-only card (v3d): no KMS
		bool monotonic = true; // DRM_CAP_TIMESTAMP_MONOTONIC; false: events stamped CLOCK_REALTIME
		int crtcs = 2;
		uint32_t pitchAlign = 64; // the driver's dumb-buffer pitch alignment
		std::vector<ConnectorSpec> connectors;
	};
	struct CrtcState {
		uint32_t id = 0;
		uint32_t fbId = 0;
		bool modeValid = false;
		drm_mode_modeinfo mode{};
		std::vector<uint32_t> connectors;
	};
	/* What a CRTC scans out: its framebuffer's pixels (XRGB8888), row by row at pitch. */
	struct Scanout {
		uint32_t fbId = 0;
		uint32_t width = 0, height = 0, pitch = 0;
		uint32_t format = 0;
		std::vector<uint8_t> bytes;
		uint32_t pixel(uint32_t x, uint32_t y) const;
	};
	struct Flip {
		uint32_t crtcId = 0;
		uint32_t fbId = 0;
		int64_t queuedNs = 0;
		int64_t vblankNs = 0;  // the vblank it landed on (0: still pending)
		int64_t eventNs = 0;   // when its event was written to the fd
		uint32_t sequence = 0;
	};

	static FakeDrmUapi &instance();

	/* Removes every card (open fds then answer ENODEV), clears faults and hooks. */
	void reset();
	/* A card; each connector's current CRTC shows a console framebuffer (the kernel's) in the
	 * connector's first mode. Returns its index. */
	int addCard(const CardSpec &spec);
	/* Object ids, by index in the spec. */
	uint32_t connectorId(int card, int index) const;
	uint32_t crtcId(int card, int index) const;
	uint32_t consoleFb(int card) const;

	CrtcState crtc(int card, uint32_t crtcId) const;
	Scanout scanout(int card, uint32_t crtcId) const;
	std::vector<Flip> flips(int card) const;
	/* The ioctls libdrm made, by name ("SETCRTC", ...), in order. */
	std::vector<std::string> calls(int card) const;
	std::vector<std::string> unknownIoctls() const;

	/* Faults. */
	std::atomic<int> busyFlips{0};          // the next N flips fail EBUSY (a commit still pending)
	void setVblanks(int card, bool running); // false: the display stops answering; flips pend
	/* Another client (a desktop, logind on a VT switch) holds DRM master from now on. */
	void giveMasterAway(int card);
	void setPermissionDenied(int card, bool denied); // open() fails EACCES (not in group video)
	/* Called before each ioctl with its name, without the fake's lock. */
	std::function<void(const std::string &name)> beforeIoctl;

	/* Leaks: card fds open, dumb buffers and framebuffers of clients still alive, mappings of
	 * dumb buffers not unmapped; and what clients left behind when they closed. */
	int openFiles() const;
	int liveDumbBuffers() const;
	int liveClientFbs() const;
	int liveMappings() const;
	int leftAtClose() const { return leftAtClose_; }

	// The shim's entry points.
	bool open(const char *path, int &ret);
	bool openDir(const char *path, int flags, int &ret);
	bool close(int fd, int &ret);
	bool ioctl(int fd, unsigned long request, void *arg, int &ret);
	bool mmap(void *addr, size_t len, int prot, int flags, int fd, int64_t offset, void *&ret);
	void munmap(void *addr, size_t len);

private:
	struct Card;
	struct File;
	struct Buffer;
	struct Fb;
	FakeDrmUapi();
	void vblankLoop();
	int handleLocked(File &f, Card &c, unsigned long request, void *arg, const std::string &name);
	Card *cardOfPath(const char *path) const;

	mutable std::mutex mutex_;
	std::condition_variable wake_;
	std::thread vblankThread_;
	std::vector<Card *> cards_;
	std::vector<Card *> retired_; // removed by reset(), kept for the fds still open on them
	std::vector<File *> files_; // by fd number
	std::vector<std::string> unknown_;
	std::vector<std::pair<void *, Buffer *>> mappings_;
	int leftAtClose_ = 0;
	std::string dirPath_; // a real directory holding one empty file per card (the listing)
	std::atomic<bool> active_{false};
};

/* A CEA/VESA mode with its timings: refresh = clock * 1000 / (htotal * vtotal). */
drm_mode_modeinfo makeMode(uint16_t w, uint16_t h, uint32_t clockKHz, uint16_t htotal, uint16_t vtotal,
			   bool preferred = false, uint32_t flags = DRM_MODE_FLAG_PHSYNC | DRM_MODE_FLAG_PVSYNC);

} // namespace relicscan::drivers::test
