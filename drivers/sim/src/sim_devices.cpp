#include "relicscan/sim/sim_devices.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "relicscan/drivers/backend_entry.h"
#include "relicscan/drivers/clock.h"
#include "relicscan/drivers/factory.h"

namespace relicscan::sim {

SimWorld::SimWorld(const SceneConfig &scene) : rig_(scene), exposureUs_(scene.rig.nominalExposureUs)
{
	pattern_ = sl::Image(scene.rig.projector.width, scene.rig.projector.height, 1, 0);
}

void SimWorld::setTurntableRad(double angleRad)
{
	std::lock_guard lock(mutex_);
	angleRad_ = angleRad;
}

double SimWorld::turntableRad() const
{
	std::lock_guard lock(mutex_);
	return angleRad_;
}

void SimWorld::show(sl::Image pattern)
{
	std::lock_guard lock(mutex_);
	pattern_ = std::move(pattern);
}

void SimWorld::setSubject(const Subject &subject)
{
	std::lock_guard lock(mutex_);
	subject_ = subject;
	subjectChanged_ = true;
}

sl::Image SimWorld::capture(bool colour)
{
	std::lock_guard lock(mutex_);
	if (!view_ || viewAngle_ != angleRad_ || subjectChanged_) {
		view_.reset(); // one view's geometry at a time (about 50 MB at 1280 x 960)
		view_ = std::make_unique<ViewGeometry>(rig_.computeView(angleRad_, subject_));
		viewAngle_ = angleRad_;
		subjectChanged_ = false;
	}
	++frames_;
	const RigConfig &rc = rig_.scene().rig;
	const SensorSettings sensor{exposureUs_ / rc.nominalExposureUs, gain_};
	sl::Image img = colour ? rig_.renderColor(*view_, pattern_, frames_, sensor)
			       : rig_.renderGray(*view_, pattern_, frames_, sensor);
	if (!manual_) {
		/* Auto exposure: half the log ratio of the target to this frame's mean level per frame. */
		++autoFrames_;
		double sum = 0.0;
		for (uint8_t v : img.data)
			sum += v;
		const double mean = std::max(sum / (255.0 * std::max<size_t>(img.data.size(), 1)), 1e-3);
		const double next = exposureUs_ * std::sqrt(rc.autoExposureTarget / mean);
		exposureUs_ = std::clamp(next, 20.0, rc.maxExposureUs);
	}
	return img;
}

void SimWorld::setExposure(double exposureUs, double gain)
{
	std::lock_guard lock(mutex_);
	manual_ = exposureUs > 0;
	if (manual_)
		exposureUs_ = std::min(exposureUs, rig_.scene().rig.maxExposureUs);
	gain_ = std::clamp(gain, 1.0, rig_.scene().rig.maxGain);
}

double SimWorld::exposureUs() const
{
	std::lock_guard lock(mutex_);
	return exposureUs_;
}

double SimWorld::gain() const
{
	std::lock_guard lock(mutex_);
	return gain_;
}

bool SimWorld::manualExposure() const
{
	std::lock_guard lock(mutex_);
	return manual_;
}

uint64_t SimWorld::autoExposedFrames() const
{
	std::lock_guard lock(mutex_);
	return autoFrames_;
}

namespace {

std::mutex gWorldMutex;
std::shared_ptr<SimWorld> gWorld;

using namespace relicscan::drivers;

class SimTurntable : public Turntable
{
public:
	SimTurntable(const StepperConfig &stepper, std::shared_ptr<SimWorld> world)
		: Turntable(stepper), world_(std::move(world)) {}
	std::string description() const override { return "sim turntable (virtual rig)"; }

protected:
	int doEnable(bool) override { return 0; }
	int doHome() override
	{
		world_->setTurntableRad(stepperConfig().homeOffsetDeg * M_PI / 180.0);
		return 0;
	}
	int doMove(int64_t microsteps, int64_t &done) override
	{
		const double perStep = 2.0 * M_PI / static_cast<double>(microstepsPerRevolution());
		world_->setTurntableRad(static_cast<double>(positionMicrosteps() + microsteps) * perStep);
		done = microsteps;
		return 0;
	}
	void doStop() override {}

private:
	std::shared_ptr<SimWorld> world_;
};

class SimProjector : public Projector
{
public:
	explicit SimProjector(std::shared_ptr<SimWorld> world) : world_(std::move(world)) {}
	std::string description() const override { return "sim projector (virtual rig)"; }

protected:
	int doOpen(DisplayMode &mode) override
	{
		const auto &p = world_->rig().scene().rig.projector;
		mode = {static_cast<uint32_t>(p.width), static_cast<uint32_t>(p.height), 60.0,
			std::to_string(p.width) + "x" + std::to_string(p.height)};
		return 0;
	}
	int doShow(const ImageView &image, int64_t &shownAtNs) override
	{
		/* Centred, black around, cropped, never scaled (the Projector contract). */
		const auto &p = world_->rig().scene().rig.projector;
		sl::Image img(p.width, p.height, 1, 0);
		const int ox = (p.width - static_cast<int>(image.width)) / 2;
		const int oy = (p.height - static_cast<int>(image.height)) / 2;
		const size_t bpp = bytesPerPixel(image.format);
		for (int y = 0; y < p.height; ++y) {
			const int sy = y - oy;
			if (sy < 0 || sy >= static_cast<int>(image.height))
				continue;
			const uint8_t *src = image.row(static_cast<uint32_t>(sy));
			for (int x = 0; x < p.width; ++x) {
				const int sx = x - ox;
				if (sx < 0 || sx >= static_cast<int>(image.width))
					continue;
				const uint8_t *px = src + sx * bpp;
				img.row(y)[x] = bpp == 1 ? px[0]
							 : static_cast<uint8_t>((299 * px[0] + 587 * px[1] + 114 * px[2]) / 1000);
			}
		}
		world_->show(std::move(img));
		shownAtNs = monotonicNowNs();
		return 0;
	}
	void doClose() override {}

private:
	std::shared_ptr<SimWorld> world_;
};

class SimCamera : public Camera
{
public:
	explicit SimCamera(std::shared_ptr<SimWorld> world) : world_(std::move(world)) {}
	std::string description() const override { return "sim camera (virtual rig)"; }

protected:
	int doOpen(const CameraFormat &requested, CameraFormat &granted) override
	{
		const auto &c = world_->rig().scene().rig.camera;
		granted = {static_cast<uint32_t>(c.width), static_cast<uint32_t>(c.height),
			   requested.format == PixelFormat::Rgb8 ? PixelFormat::Rgb8 : PixelFormat::Grey8, requested.fps};
		return 0;
	}
	int doSetControls(const CameraControls &c) override
	{
		/* An exposure set is manual; auto exposure off without one locks the exposure it had;
		 * auto exposure on (without an exposure) gives the camera its own back. */
		const double gain = c.analogueGain.value_or(world_->gain());
		if (c.exposureUs)
			world_->setExposure(*c.exposureUs, gain);
		else if (c.autoExposure)
			world_->setExposure(*c.autoExposure ? 0.0 : world_->exposureUs(), gain);
		else
			world_->setExposure(world_->manualExposure() ? world_->exposureUs() : 0.0, gain);
		return 0;
	}
	CameraControls doReadControls() const override
	{
		CameraControls c;
		c.autoExposure = !world_->manualExposure();
		if (world_->manualExposure())
			c.exposureUs = world_->exposureUs();
		c.analogueGain = world_->gain();
		return c;
	}
	int doStart() override { return 0; }
	int doStop() override { return 0; }
	void doClose() override {}
	int doGrab(int64_t notBeforeNs, int64_t, Frame &frame) override
	{
		const bool colour = format().format == PixelFormat::Rgb8;
		const sl::Image img = world_->capture(colour);
		frame.allocate(static_cast<uint32_t>(img.width), static_cast<uint32_t>(img.height),
			       colour ? PixelFormat::Rgb8 : PixelFormat::Grey8);
		std::memcpy(frame.data.data(), img.data.data(), img.data.size());
		frame.sequence = ++sequence_;
		/* The exposure starts now, after what was shown reached the screen. */
		frame.timestampNs = std::max(monotonicNowNs(), notBeforeNs);
		return 0;
	}

private:
	std::shared_ptr<SimWorld> world_;
	uint64_t sequence_ = 0;
};

using DeviceResult = Result<std::unique_ptr<Device>>;

} // namespace

void setSimWorld(std::shared_ptr<SimWorld> world)
{
	std::lock_guard lock(gWorldMutex);
	gWorld = std::move(world);
}

std::shared_ptr<SimWorld> simWorld()
{
	std::lock_guard lock(gWorldMutex);
	if (!gWorld)
		gWorld = std::make_shared<SimWorld>(defaultScene());
	return gWorld;
}

int registerSimBackends()
{
	int ret = registerBackend(DeviceKind::Turntable, "sim", [](const DeviceUri &, const DeviceConfig &c) -> DeviceResult {
		const auto *config = configAs<TurntableConfig>(c);
		if (!config)
			return DeviceResult::failure(-EINVAL, "not a turntable config");
		if (auto why = config->stepper.validate(); !why.empty())
			return DeviceResult::failure(-EINVAL, why);
		return std::unique_ptr<Device>(new SimTurntable(config->stepper, simWorld()));
	});
	if (ret < 0 && ret != -EEXIST)
		return ret;
	ret = registerBackend(DeviceKind::Camera, "sim", [](const DeviceUri &, const DeviceConfig &) -> DeviceResult {
		return std::unique_ptr<Device>(new SimCamera(simWorld()));
	});
	if (ret < 0 && ret != -EEXIST)
		return ret;
	ret = registerBackend(DeviceKind::Projector, "sim", [](const DeviceUri &, const DeviceConfig &) -> DeviceResult {
		return std::unique_ptr<Device>(new SimProjector(simWorld()));
	});
	return ret == -EEXIST ? 0 : ret;
}

} // namespace relicscan::sim
