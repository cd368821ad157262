/* The only file that calls libcamera (0.0.3, Debian 12). */
#include "relicscan/drivers/libcamera/libcamera_session.h"

#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <deque>
#include <mutex>
#include <sys/mman.h>

#include <libcamera/libcamera.h>

#include "relicscan/common/log.h"
#include "relicscan/drivers/clock.h"
#include "libcamera_controls.h"

namespace relicscan::drivers {

namespace {

namespace lc = libcamera;

const auto &logger()
{
	static const auto l = log::category("libcamera");
	return l;
}

/* libcamera allows one CameraManager per process: shared, started once, stopped with the last user. */
std::shared_ptr<lc::CameraManager> sharedManager(int &error)
{
	static std::mutex mutex;
	static std::weak_ptr<lc::CameraManager> weak;
	std::lock_guard lock(mutex);
	error = 0;
	if (auto cm = weak.lock())
		return cm;
	setenv("LIBCAMERA_LOG_LEVELS", "*:ERROR", 0); // its chatter on stderr, unless asked for
	std::shared_ptr<lc::CameraManager> cm(new lc::CameraManager, [](lc::CameraManager *p) {
		p->stop();
		delete p;
	});
	if (int ret = cm->start(); ret < 0) {
		error = ret;
		return nullptr;
	}
	weak = cm;
	return cm;
}

LcCameraInfo infoOf(const lc::Camera &camera)
{
	LcCameraInfo info;
	info.id = camera.id();
	info.model = camera.properties().get(lc::properties::Model).value_or("");
	return info;
}

int optionsOf(lc::Camera &camera, std::vector<LcStreamOption> &out)
{
	auto config = camera.generateConfiguration({lc::StreamRole::StillCapture});
	if (!config || config->empty())
		return -EINVAL;
	const lc::StreamFormats &formats = config->at(0).formats();
	for (const lc::PixelFormat &pf : formats.pixelformats()) {
		LcStreamOption o;
		o.fourcc = pf.fourcc();
		for (const lc::Size &s : formats.sizes(pf))
			o.sizes.push_back({s.width, s.height});
		out.push_back(std::move(o));
	}
	return 0;
}

class LibcameraSession : public LcBackend
{
public:
	~LibcameraSession() override { release(); }

	int startManager() override
	{
		int err = 0;
		manager_ = sharedManager(err);
		return manager_ ? 0 : err;
	}

	std::vector<LcCameraInfo> cameras() override
	{
		std::vector<LcCameraInfo> out;
		if (manager_)
			for (const auto &c : manager_->cameras())
				out.push_back(infoOf(*c));
		return out;
	}

	int acquire(const std::string &id) override
	{
		camera_ = manager_ ? manager_->get(id) : nullptr;
		if (!camera_)
			return -ENODEV;
		if (int ret = camera_->acquire(); ret < 0) {
			camera_.reset();
			return ret;
		}
		camera_->requestCompleted.connect(this, &LibcameraSession::onRequestCompleted);
		camera_->disconnected.connect(this, &LibcameraSession::onDisconnected);
		return 0;
	}

	LcControlSupport controlSupport() override
	{
		LcControlSupport s;
		if (!camera_)
			return s;
		const lc::ControlInfoMap &m = camera_->controls();
		auto has = [&](const lc::ControlId &id) { return m.find(&id) != m.end(); };
		s.exposure = has(lc::controls::ExposureTime);
		s.analogueGain = has(lc::controls::AnalogueGain);
		s.aeEnable = has(lc::controls::AeEnable);
		s.colourGains = has(lc::controls::ColourGains) && has(lc::controls::AwbEnable);
		s.frameDuration = has(lc::controls::FrameDurationLimits);
		return s;
	}

	int streamOptions(std::vector<LcStreamOption> &options) override
	{
		return camera_ ? optionsOf(*camera_, options) : -ENODEV;
	}

	int configure(LcStreamConfig &cfg) override
	{
		config_ = camera_->generateConfiguration({lc::StreamRole::StillCapture});
		if (!config_ || config_->empty())
			return -EINVAL;
		lc::StreamConfiguration &sc = config_->at(0);
		sc.pixelFormat = lc::PixelFormat(cfg.fourcc);
		sc.size = lc::Size(cfg.width, cfg.height);
		sc.bufferCount = cfg.bufferCount;
		if (config_->validate() == lc::CameraConfiguration::Invalid)
			return -EINVAL;
		if (int ret = camera_->configure(config_.get()); ret < 0)
			return ret;
		stream_ = sc.stream();
		allocator_ = std::make_unique<lc::FrameBufferAllocator>(camera_);
		if (int ret = allocator_->allocate(stream_); ret < 0)
			return ret;
		const auto &buffers = allocator_->buffers(stream_);
		for (size_t i = 0; i < buffers.size(); ++i) {
			/* One dmabuf, planes back to back: what the converter reads. */
			std::vector<LcPlane> planes;
			for (const auto &p : buffers[i]->planes())
				planes.push_back({p.fd.get(), p.offset, p.length});
			auto m = lcMapping(planes);
			if (!m) {
				logger()->error("buffer {}: {}", i, m.message());
				return m.error();
			}
			void *map = mmap(nullptr, m->length, PROT_READ, MAP_SHARED, planes[0].fd, 0);
			if (map == MAP_FAILED)
				return -errno;
			maps_.push_back({static_cast<uint8_t *>(map), m->length, m->dataOffset});
			std::unique_ptr<lc::Request> request = camera_->createRequest(i);
			if (!request)
				return -ENOMEM;
			if (int ret = request->addBuffer(stream_, buffers[i].get()); ret < 0)
				return ret;
			requests_.push_back(std::move(request));
		}
		cfg.fourcc = sc.pixelFormat.fourcc();
		cfg.width = sc.size.width;
		cfg.height = sc.size.height;
		cfg.stride = sc.stride;
		cfg.frameSize = sc.frameSize;
		cfg.bufferCount = unsigned(buffers.size());
		return 0;
	}

	int start(const LcControls &controls) override
	{
		lc::ControlList list(lc::controls::controls);
		/* Controls the camera lacks are not sent (libcamera would log an error for each, on every
		 * request): said once here. */
		const auto missing = applyLcControls(list, controls, &camera_->controls());
		if (!missing.empty()) {
			std::string names;
			for (const auto &n : missing)
				names += (names.empty() ? "" : ", ") + n;
			logger()->warn("{}: the camera has no {}: not set", camera_->id(), names);
		}
		{
			std::lock_guard lock(mutex_);
			completed_.clear();
		}
		return camera_->start(&list);
	}

	int queue(unsigned buffer, const LcControls &controls) override
	{
		if (buffer >= requests_.size())
			return -EINVAL;
		{
			std::lock_guard lock(mutex_);
			if (disconnected_)
				return -ENODEV;
		}
		lc::Request *r = requests_[buffer].get();
		r->reuse(lc::Request::ReuseBuffers);
		applyLcControls(r->controls(), controls, &camera_->controls());
		return camera_->queueRequest(r);
	}

	int waitCompletion(int timeoutMs, LcCompletion &c) override
	{
		std::unique_lock lock(mutex_);
		if (!cv_.wait_for(lock, std::chrono::milliseconds(timeoutMs),
				  [&] { return disconnected_ || !completed_.empty(); }))
			return -ETIMEDOUT;
		if (disconnected_)
			return -ENODEV;
		lc::Request *r = completed_.front();
		completed_.pop_front();
		lock.unlock();

		c.buffer = unsigned(r->cookie());
		std::optional<lc::FrameMetadata::Status> bufferStatus;
		const lc::ControlList &meta = r->metadata();
		c.sensorTimestampNs = meta.get(lc::controls::SensorTimestamp);
		c.exposureUs = meta.get(lc::controls::ExposureTime);
		c.frameDurationUs = meta.get(lc::controls::FrameDuration);
		if (lc::FrameBuffer *b = r->findBuffer(stream_)) {
			const lc::FrameMetadata &fm = b->metadata();
			c.sequence = fm.sequence;
			c.bytesused = 0;
			for (const auto &p : fm.planes())
				c.bytesused += p.bytesused;
			bufferStatus = fm.status;
		}
		const LcOutcome outcome = lcOutcome(r->status(), bufferStatus);
		c.cancelled = outcome.cancelled;
		c.error = outcome.error;
		if (c.buffer < maps_.size())
			c.data = maps_[c.buffer].data + maps_[c.buffer].offset;
		return 0;
	}

	int stop() override
	{
		int ret = camera_ ? camera_->stop() : 0;
		std::lock_guard lock(mutex_);
		completed_.clear();
		return ret;
	}

	void release() override
	{
		for (auto &m : maps_)
			munmap(m.data, m.length);
		maps_.clear();
		requests_.clear();
		if (allocator_ && stream_)
			allocator_->free(stream_);
		allocator_.reset();
		config_.reset();
		stream_ = nullptr;
		if (camera_) {
			camera_->requestCompleted.disconnect(this);
			camera_->disconnected.disconnect(this);
			camera_->release();
			camera_.reset();
		}
	}

	int64_t nowNs() override { return monotonicNowNs(); }

private:
	struct Map {
		uint8_t *data;
		size_t length;
		size_t offset;
	};

	/* libcamera's thread. */
	void onRequestCompleted(lc::Request *request)
	{
		{
			std::lock_guard lock(mutex_);
			completed_.push_back(request);
		}
		cv_.notify_all();
	}

	void onDisconnected()
	{
		logger()->warn("camera disconnected");
		{
			std::lock_guard lock(mutex_);
			disconnected_ = true;
		}
		cv_.notify_all();
	}

	std::shared_ptr<lc::CameraManager> manager_;
	std::shared_ptr<lc::Camera> camera_;
	std::unique_ptr<lc::CameraConfiguration> config_;
	std::unique_ptr<lc::FrameBufferAllocator> allocator_;
	lc::Stream *stream_ = nullptr;
	std::vector<std::unique_ptr<lc::Request>> requests_;
	std::vector<Map> maps_;
	std::mutex mutex_;
	std::condition_variable cv_;
	std::deque<lc::Request *> completed_;
	bool disconnected_ = false;
};

} // namespace

std::unique_ptr<LcBackend> makeLibcameraSession()
{
	return std::make_unique<LibcameraSession>();
}

Result<std::vector<LcCameraListing>> listLibcameraCameras()
{
	using R = Result<std::vector<LcCameraListing>>;
	int err = 0;
	auto cm = sharedManager(err);
	if (!cm)
		return R::failure(err, "libcamera camera manager did not start: " + errorName(err));
	std::vector<LcCameraListing> out;
	for (const auto &camera : cm->cameras()) {
		LcCameraListing l;
		l.info = infoOf(*camera);
		if (int ret = optionsOf(*camera, l.stillFormats); ret < 0)
			l.error = "no still configuration: " + errorName(ret);
		out.push_back(std::move(l));
	}
	return out;
}

} // namespace relicscan::drivers
