#include "scan_session.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <optional>
#include <thread>

#include "relicscan/common/log.h"
#include "relicscan/sl/reflectance.h"
#include "relicscan/sl/triangulate.h"

namespace relicscan::station {

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t)
{
	return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

/* "camera: grab failed: EIO (Input/output error): grab: injected fault" */
Status deviceStatus(const drivers::Device &device, const std::string &call, int error)
{
	const StatusCode code = error == -ENODEV || error == -ENOENT ? StatusCode::NotFound
				: error == -EINVAL                   ? StatusCode::InvalidArgument
								     : StatusCode::IoError;
	std::string m = std::string(drivers::deviceKindName(device.kind())) + ": " + call + " failed: " +
			drivers::errorName(error);
	if (!device.lastError().empty())
		m += ": " + device.lastError();
	return {code, m};
}

/* One view's frames, from capture to reconstruction. */
struct CapturedView {
	int index = 0;
	double turntableRad = 0.0;
	std::vector<sl::Image> frames; // grey, one per pattern
	sl::Image colour;              // the white frame as captured
	sl::Image black;               // the black frame as captured (for the reflectance)
	std::vector<float> signalScale; // HDR with the reflectance: per pixel, to the base's signal
};

/* Puts the devices back (blank screen, camera closed, motor off), also when the scan failed. */
class DeviceGuard
{
public:
	explicit DeviceGuard(const ScanDevices &d) : d_(d) {}
	~DeviceGuard()
	{
		if (cameraOpen)
			d_.camera.close();
		if (projectorOpen) {
			int64_t t = 0;
			(void)d_.projector.blank(t);
			d_.projector.close();
		}
		if (tableEnabled)
			(void)d_.turntable.enable(false);
	}
	bool tableEnabled = false, projectorOpen = false, cameraOpen = false;

private:
	const ScanDevices &d_;
};

/* Decode, triangulate (column planes), turntable frame, crop, voxels. */
class Reconstructor
{
public:
	Reconstructor(const sl::PatternSet &set, const sl::Calibration &c, const ScanSessionOptions &o)
		: set_(set), calibration_(c), options_(o), triangulator_(c) {}

	Status run(CapturedView &v, ScanView &out, ScanSessionTimings &t)
	{
		ViewStageTimings &st = t.lastView;
		st = {};
		auto t0 = Clock::now();
		std::vector<const sl::Image *> ptrs;
		for (const auto &f : v.frames)
			ptrs.push_back(&f);
		sl::decodeInto(set_, ptrs, options_.decode, decoded_);
		if (!decoded_.status.ok())
			return {decoded_.status.code(), "view " + std::to_string(v.index) + ": " + decoded_.status.message()};
		v.frames.clear();
		v.frames.shrink_to_fit();
		st.decodeMs = msSince(t0);
		t.decodeMs += st.decodeMs;
		t0 = Clock::now();
		auto lap = [&t0] {
			const double ms = msSince(t0);
			t0 = Clock::now();
			return ms;
		};
		const auto tView = t0;
		sl::TriangulateResult tr = triangulator_.triangulate(decoded_, &v.colour);
		if (!tr.status.ok())
			return {tr.status.code(), "view " + std::to_string(v.index) + ": " + tr.status.message()};
		if (Status st = reflectance(v, tr); !st.ok())
			return {st.code(), "view " + std::to_string(v.index) + ": " + st.message()};
		out.index = v.index;
		out.turntableRad = v.turntableRad;
		out.validPixels = decoded_.validCount;
		out.points = tr.cloud.size();
		st.triangulateMs = lap();
		out.cloud = sl::voxelDownsample(
			sl::cropToRelic(sl::toTurntableFrame(tr.cloud, calibration_, v.turntableRad), options_.crop),
			options_.crop.voxelMm);
		out.keptPoints = out.cloud.size();
		st.cropVoxelsMs = lap();
		if (options_.merger) {
			out.cloud = sl::removeOutliers(std::move(out.cloud), options_.crop);
			st.outliersMs = lap();
			options_.merger->add(out.cloud, options_.crop);
			out.cloud = {};
			st.foldMs = lap();
		}
		v.colour = {};
		v.black = {};
		t.triangulateMs += msSince(tView);
		return {};
	}

private:
	/* The colour as the surface's reflectance, weighted for the merge (sl/reflectance.h). */
	Status reflectance(const CapturedView &v, sl::TriangulateResult &tr) const
	{
		if (!options_.reflectance || v.black.empty())
			return {};
		sl::ReflectanceOptions ro = options_.reflectanceOptions;
		ro.gamma = options_.decode.gamma;
		const sl::ReflectanceResult rr =
			sl::computeReflectance(tr, v.colour, v.black, calibration_, 1, ro, v.signalScale);
		if (!rr.status.ok())
			return rr.status;
		sl::applyReflectance(tr, rr);
		return {};
	}

	const sl::PatternSet &set_;
	const sl::Calibration &calibration_;
	const ScanSessionOptions &options_;
	sl::Triangulator triangulator_;
	sl::DecodeResult decoded_; // memory reused from view to view
};

/* Manual exposure and gain (auto exposure off). */
Status lockExposure(drivers::Camera &camera, const sl::ExposureSetting &e)
{
	drivers::CameraControls c;
	c.exposureUs = e.exposureUs;
	c.analogueGain = e.gain;
	c.autoExposure = false;
	if (int err = camera.setControls(c); err < 0)
		return deviceStatus(camera, "set exposure " + std::to_string(std::lround(e.exposureUs)) + " us", err);
	return {};
}

/* Shows pattern image `p` and grabs the first frame exposed after it reached the screen (and after
 * notBeforeNs) as grey (and colour when asked). */
Status showAndGrab(const ScanDevices &d, const sl::Image &p, int64_t notBeforeNs, int64_t timeoutNs,
		   drivers::Frame &frame, sl::Image &grey, sl::Image *colour, const std::string &what)
{
	const drivers::ImageView iv{static_cast<uint32_t>(p.width), static_cast<uint32_t>(p.height),
				    drivers::PixelFormat::Grey8, static_cast<uint32_t>(p.width), p.data.data()};
	int64_t shownAt = 0;
	if (int e = d.projector.show(iv, shownAt); e < 0)
		return deviceStatus(d.projector, "show " + what, e);
	if (int e = d.camera.grab(std::max(shownAt, notBeforeNs), timeoutNs, frame); e < 0)
		return deviceStatus(d.camera, "grab " + what, e);
	if (frame.width != d.camera.format().width || frame.height != d.camera.format().height)
		return {StatusCode::Internal, "camera: a frame of another size than granted"};
	return frameToImages(frame, grey, colour);
}

/* The relic's mask in a view: the pixels whose decoded point lies on the relic (in the crop,
 * above the plate), each image row filled between its first and last such pixel (a relic's
 * outline is about convex along a row; the fill takes in what did not decode: clipped
 * highlights, too dark patches). */
std::vector<uint8_t> relicMask(const sl::PatternSet &set, const std::vector<sl::Image> &frames,
			       const sl::Calibration &calibration, const ScanSessionOptions &o, double turntableRad,
			       size_t &onRelic)
{
	std::vector<const sl::Image *> ptrs;
	for (const auto &f : frames)
		ptrs.push_back(&f);
	const sl::DecodeResult dec = sl::decode(set, ptrs, o.decode);
	onRelic = 0;
	if (!dec.status.ok())
		return {};
	const sl::Triangulator tri(calibration);
	const sl::TriangulateResult tr = tri.triangulate(dec, nullptr);
	if (!tr.status.ok())
		return {};
	const cloud::PointCloud world = sl::toTurntableFrame(tr.cloud, calibration, turntableRad);
	const int w = dec.width, h = dec.height;
	std::vector<int> lo(static_cast<size_t>(h), w), hi(static_cast<size_t>(h), -1);
	for (size_t k = 0; k < world.size() && k < tr.pixel.size(); ++k) {
		const Eigen::Vector3f &p = world.points[k];
		if (p.z() < o.crop.plateMarginMm + 1.0 || p.z() > o.crop.maxHeightMm ||
		    std::hypot(p.x(), p.y()) > o.crop.maxRadiusMm)
			continue;
		const int y = static_cast<int>(tr.pixel[k] / static_cast<uint32_t>(w));
		const int x = static_cast<int>(tr.pixel[k] % static_cast<uint32_t>(w));
		lo[static_cast<size_t>(y)] = std::min(lo[static_cast<size_t>(y)], x);
		hi[static_cast<size_t>(y)] = std::max(hi[static_cast<size_t>(y)], x);
		++onRelic;
	}
	std::vector<uint8_t> mask(static_cast<size_t>(w) * h, 0);
	for (int y = 0; y < h; ++y)
		for (int x = lo[static_cast<size_t>(y)]; x <= hi[static_cast<size_t>(y)]; ++x)
			mask[static_cast<size_t>(y) * w + x] = 1;
	return mask;
}

/* Per pixel the largest of its channels (grey: the image). */
sl::Image maxChannel(const sl::Image &im)
{
	if (im.channels == 1)
		return im;
	sl::Image m(im.width, im.height, 1);
	for (int y = 0; y < im.height; ++y) {
		const uint8_t *src = im.row(y);
		uint8_t *dst = m.row(y);
		for (int x = 0; x < im.width; ++x) {
			uint8_t v = src[static_cast<size_t>(x) * im.channels];
			for (int c = 1; c < im.channels; ++c)
				v = std::max(v, src[static_cast<size_t>(x) * im.channels + c]);
			dst[x] = v;
		}
	}
	return m;
}

/* Exposure per relic, at the view the table stands on: the relic's mask from a capture of the
 * whole set (the signal times 4 until at least 500 pixels decode on the relic, at most 4 tries),
 * then white and black frames until the white's 99th percentile in the mask sits just under
 * saturation (at most 6 steps), the brackets from the levels there. The exposure is left locked
 * at the base. */
Status meterRelic(const ScanDevices &d, const sl::PatternSet &set, const std::vector<sl::Image> &images,
		  const sl::Calibration &calibration, const ScanSessionOptions &o, double turntableRad,
		  int64_t notBeforeNs, ExposureReport &report)
{
	const auto t0 = Clock::now();
	const sl::ExposureLimits &lim = o.exposureLimits;
	sl::ExposureSetting e = sl::settingForScale(o.startExposureUs, lim);
	const int white = set.indexOf(sl::FrameKind::White), black = set.indexOf(sl::FrameKind::Black);
	drivers::Frame frame;
	std::vector<uint8_t> mask;
	for (int attempt = 0; attempt < 4 && mask.empty(); ++attempt) {
		if (Status st = lockExposure(d.camera, e); !st.ok())
			return st;
		std::vector<sl::Image> frames(images.size());
		for (size_t i = 0; i < images.size(); ++i) {
			if (Status st = showAndGrab(d, images[i], notBeforeNs, o.grabTimeoutNs, frame, frames[i], nullptr,
						    "metering pattern " + std::to_string(i));
			    !st.ok())
				return st;
			++report.meteringFrames;
		}
		size_t onRelic = 0;
		mask = relicMask(set, frames, calibration, o, turntableRad, onRelic);
		if (onRelic < 500) {
			mask.clear();
			const sl::ExposureSetting up = sl::settingForScale(e.scale() * 4.0, lim);
			if (up.scale() <= e.scale())
				break;
			e = up;
		}
	}
	if (mask.empty()) {
		/* Nothing decoded above the plate: the scan goes on at the first setting, locked, and says so
		 * (an empty plate ends later as a scan without points, with its own message). */
		report.base = sl::settingForScale(o.startExposureUs, lim);
		report.brackets.exposures = {report.base};
		report.brackets.reason = "no relic decoded in view 0 at exposures up to " +
					 std::to_string(std::lround(e.scale())) + " us: the first setting kept";
		if (Status st = lockExposure(d.camera, report.base); !st.ok())
			return st;
		report.readBack = d.camera.readControls();
		report.meteringMs = msSince(t0);
		log::category("scan")->warn("scan: exposure not metered: {}", report.brackets.reason);
		return {};
	}
	sl::Image w, b, wc, bc;
	for (int step = 0; step < 6; ++step) {
		if (Status st = lockExposure(d.camera, e); !st.ok())
			return st;
		if (Status st = showAndGrab(d, images[static_cast<size_t>(white)], notBeforeNs, o.grabTimeoutNs, frame, w,
					    &wc, "metering white");
		    !st.ok())
			return st;
		if (Status st = showAndGrab(d, images[static_cast<size_t>(black)], notBeforeNs, o.grabTimeoutNs, frame, b,
					    &bc, "metering black");
		    !st.ok())
			return st;
		report.meteringFrames += 2;
		/* Metered on each pixel's brightest channel: the colour (the reflectance) needs every
		 * channel unclipped, and a red relic's red clips well before its luminance does. */
		report.levels =
			sl::measureMask(maxChannel(wc), maxChannel(bc), mask, lim.saturatedLevel, o.hdr.minModulation);
		const sl::MeterStep ms = sl::meterStep(e, report.levels, lim);
		if (ms.done)
			break;
		e = ms.next;
	}
	report.metered = true;
	report.base = e;
	report.brackets = sl::planBrackets(e, report.levels, o.hdr, lim);
	if (Status st = lockExposure(d.camera, e); !st.ok())
		return st;
	report.readBack = d.camera.readControls();
	report.meteringMs = msSince(t0);
	return {};
}

/* The other exposures of a view (the base's frames, white and black are in v): the bracketed
 * frames at each, then the base locked again, and the frames fused per pixel. Without a black
 * index the colour is the fused white frames, each pixel scaled to the base exposure. With one
 * (the reflectance), each pixel's white and black are those of the exposure its fusion chose,
 * as captured, and v.signalScale the factor to the base's signal: a pixel too dark in the base
 * gets its reflectance from the longer exposure's (white - black), its 8-bit steps and noise a
 * quarter of the base's there, the same exposure its geometry is decoded from. */
Status captureBrackets(const ScanDevices &d, const std::vector<sl::Image> &images, const std::vector<int> &bracketed,
		       int white, int black, const ExposureReport &report, int saturatedLevel, int64_t notBeforeNs,
		       int64_t timeoutNs, CapturedView &v)
{
	const sl::BracketPlan &plan = report.brackets;
	const size_t nb = plan.exposures.size();
	std::vector<std::vector<sl::Image>> brackets(nb);
	std::vector<sl::Image> colours(nb), blacks(nb);
	drivers::Frame frame;
	for (size_t b = 0; b < nb; ++b) {
		if (b == plan.base)
			continue;
		if (Status st = lockExposure(d.camera, plan.exposures[b]); !st.ok())
			return st;
		brackets[b].resize(images.size());
		for (int i : bracketed)
			if (Status st = showAndGrab(d, images[static_cast<size_t>(i)], notBeforeNs, timeoutNs, frame,
						    brackets[b][static_cast<size_t>(i)],
						    i == white		     ? &colours[b]
						    : black >= 0 && i == black ? &blacks[b]
									       : nullptr,
						    "view " + std::to_string(v.index) + " exposure " + std::to_string(b) +
							    " pattern " + std::to_string(i));
			    !st.ok())
				return st;
	}
	if (Status st = lockExposure(d.camera, plan.exposures[plan.base]); !st.ok())
		return st;
	brackets[plan.base] = std::move(v.frames);
	colours[plan.base] = std::move(v.colour);
	blacks[plan.base] = std::move(v.black);
	/* Saturation per bracket on the white frame's brightest channel (a clipped red bends the
	 * grey before the grey clips, its phase and its colour with it). */
	std::vector<sl::Image> brightest(nb);
	std::vector<const sl::Image *> sp;
	for (size_t b = 0; b < nb; ++b) {
		brightest[b] = maxChannel(colours[b]);
		sp.push_back(&brightest[b]);
	}
	std::vector<uint8_t> choice;
	sl::fuseBrackets(brackets, plan.base, white, saturatedLevel, sp, v.frames, choice);
	std::vector<const sl::Image *> cp, bp;
	std::vector<double> scale;
	for (size_t b = 0; b < nb; ++b) {
		cp.push_back(&colours[b]);
		bp.push_back(&blacks[b]);
		scale.push_back(plan.exposures[plan.base].scale() / plan.exposures[b].scale());
	}
	if (black < 0) {
		v.colour = sl::fuseColour(cp, choice, scale);
		return {};
	}
	const std::vector<double> asCaptured(nb, 1.0);
	v.colour = sl::fuseColour(cp, choice, asCaptured);
	v.black = sl::fuseColour(bp, choice, asCaptured);
	v.signalScale.resize(choice.size());
	for (size_t i = 0; i < choice.size(); ++i)
		v.signalScale[i] = static_cast<float>(scale[std::min<size_t>(choice[i], nb - 1)]);
	return {};
}

} // namespace

Status frameToImages(const drivers::Frame &f, sl::Image &grey, sl::Image *colour)
{
	const int w = static_cast<int>(f.width), h = static_cast<int>(f.height);
	if (f.format != drivers::PixelFormat::Grey8 && f.format != drivers::PixelFormat::Rgb8)
		return {StatusCode::InvalidArgument,
			std::string("camera: relicscan reads grey8 or rgb8 frames (a scan, a calibration, a label), not ") + drivers::pixelFormatName(f.format)};
	if (f.data.size() < static_cast<size_t>(f.stride) * f.height)
		return {StatusCode::Internal, "camera: a frame smaller than its size says"};
	grey = sl::Image(w, h, 1);
	const bool rgb = f.format == drivers::PixelFormat::Rgb8;
	for (int y = 0; y < h; ++y) {
		const uint8_t *src = f.row(static_cast<uint32_t>(y));
		uint8_t *dst = grey.row(y);
		if (!rgb) {
			std::memcpy(dst, src, static_cast<size_t>(w));
			continue;
		}
		for (int x = 0; x < w; ++x)
			dst[x] = static_cast<uint8_t>((299u * src[3 * x] + 587u * src[3 * x + 1] + 114u * src[3 * x + 2] + 500u) / 1000u);
	}
	if (colour) {
		if (!rgb) {
			*colour = grey;
		} else {
			*colour = sl::Image(w, h, 3);
			for (int y = 0; y < h; ++y)
				std::memcpy(colour->row(y), f.row(static_cast<uint32_t>(y)), static_cast<size_t>(w) * 3);
		}
	}
	return {};
}

namespace {
constexpr const char *kCancelled = ": cancelled on request";
} // namespace

Status cancelledStatus(const std::string &what)
{
	return {StatusCode::Internal, what + kCancelled};
}

bool isCancelled(const Status &status)
{
	const std::string &m = status.message();
	const std::string k = kCancelled;
	return !status.ok() && m.size() >= k.size() && m.compare(m.size() - k.size(), k.size(), k) == 0;
}

namespace {

/* The worker: one view at a time. The capture hands a view over only when the worker is idle,
 * so at most two views' frames exist: the one reconstructed and the one captured. Without
 * overlap there is no thread: the capture reconstructs each view itself (process()) before it
 * turns to the next. */
class ViewWorker
{
public:
	ViewWorker(Reconstructor &reconstructor, const ScanSessionOptions &options, ScanSessionResult &r)
		: reconstructor_(reconstructor), options_(options), r_(r) {}

	/* The thread, when the views overlap. */
	void start()
	{
		if (options_.overlap)
			thread_ = std::thread([this] { loop(); });
	}

	bool running() const { return thread_.joinable(); }

	/* A view's frames came (+1) or went (-1); the peak is the result's. */
	void noteHeld(int delta)
	{
		std::lock_guard lock(mutex_);
		held_ += delta;
		r_.peakViewsHeld = std::max(r_.peakViewsHeld, held_);
	}

	/* Reconstructs v (its frames let go), the view into the result. */
	Status process(CapturedView &v)
	{
		ScanView out;
		Status st = reconstructor_.run(v, out, r_.timings);
		v = {};
		noteHeld(-1);
		if (!st.ok())
			return st;
		r_.views.push_back(std::move(out));
		if (options_.progress)
			options_.progress(static_cast<int>(r_.views.size()), options_.views);
		return {};
	}

	/* The worker has failed a view: the capture stops. */
	bool failed()
	{
		std::lock_guard lock(mutex_);
		return !status_.ok();
	}

	/* Waits until the worker is idle and hands v over; false when the worker failed meanwhile (v
	 * is dropped). */
	bool handOver(CapturedView &v)
	{
		const auto tw = Clock::now();
		std::unique_lock lock(mutex_);
		cv_.wait(lock, [&] { return !busy_; });
		r_.timings.waitMs += msSince(tw);
		if (!status_.ok()) {
			--held_; // this view is dropped
			return false;
		}
		busy_ = true;
		slot_ = std::move(v);
		cv_.notify_all();
		return true;
	}

	/* Waits for the view handed over last, then ends the thread. */
	void finish()
	{
		const auto tw = Clock::now();
		{
			std::unique_lock lock(mutex_);
			cv_.wait(lock, [&] { return !busy_; });
			finish_ = true;
			cv_.notify_all();
		}
		thread_.join();
		r_.timings.waitMs += msSince(tw);
	}

	/* The first view the worker failed (read after finish()). */
	const Status &status() const { return status_; }

private:
	void loop()
	{
		for (;;) {
			CapturedView v;
			{
				std::unique_lock lock(mutex_);
				cv_.wait(lock, [&] { return slot_.has_value() || finish_; });
				if (!slot_)
					return;
				v = std::move(*slot_);
				slot_.reset();
			}
			Status st = process(v);
			std::lock_guard lock(mutex_);
			busy_ = false;
			if (!st.ok() && status_.ok())
				status_ = st;
			cv_.notify_all();
		}
	}

	Reconstructor &reconstructor_;
	const ScanSessionOptions &options_;
	ScanSessionResult &r_;
	std::mutex mutex_;
	std::condition_variable cv_;
	std::optional<CapturedView> slot_;
	bool busy_ = false, finish_ = false;
	Status status_;
	int held_ = 0;
	std::thread thread_;
};

/* How the views' loop ended: the capture's status and the worker's. */
struct ViewsOutcome {
	Status capture;
	Status worker;
};

/* One runScanSession(): its stages in the order they run, and what they share (the devices'
 * guard, the rendered patterns, the result they fill). Each stage returns its failure; the
 * guard puts the devices back when the run goes out of scope. */
class SessionRun
{
public:
	SessionRun(const ScanDevices &devices, const sl::PatternSet &patterns, const sl::Calibration &calibration,
		   const ScanSessionOptions &options, ScanSessionResult &r)
		: devices_(devices), patterns_(patterns), calibration_(calibration), options_(options), r_(r),
		  guard_(devices), white_(patterns.indexOf(sl::FrameKind::White)),
		  black_(options.reflectance ? patterns.indexOf(sl::FrameKind::Black) : -1),
		  cancelStatus_(cancelledStatus("scan"))
	{
	}

	Status checkInputs() const;
	Status bringUp();
	void renderPatterns();
	Status meter();
	ViewsOutcome captureAndReconstruct();
	void bringDown(ViewsOutcome outcome);

private:
	bool cancelled() const { return options_.cancel && options_.cancel->load(std::memory_order_relaxed); }
	Status captureViews(ViewWorker &worker);
	Status captureView(CapturedView &v);
	Status captureFrames(CapturedView &v, int64_t settledAt);

	const ScanDevices &devices_;
	const sl::PatternSet &patterns_;
	const sl::Calibration &calibration_;
	const ScanSessionOptions &options_;
	ScanSessionResult &r_;
	DeviceGuard guard_;
	const int white_, black_; // pattern indices; black -1 without the reflectance
	const Status cancelStatus_;
	std::vector<sl::Image> images_; // the patterns, rendered
	std::vector<int> bracketed_;    // the frames HDR's other exposures grab again
};

/* What the scan cannot run with, before any device is touched. */
Status SessionRun::checkInputs() const
{
	if (options_.views < 1 || options_.views > 360)
		return {StatusCode::InvalidArgument, "scan: views must be in 1..360"};
	if (!calibration_.hasAxis)
		return {StatusCode::InvalidArgument, "scan: the calibration has no turntable axis"};
	if (white_ < 0)
		return {StatusCode::InvalidArgument, "scan: the pattern set has no white frame"};
	return {};
}

/* Devices up: motor on, home, screen, camera streaming. Each device is marked in the guard as
 * soon as it is up, so that a failure further on puts it back. */
Status SessionRun::bringUp()
{
	drivers::Turntable &table = devices_.turntable;
	drivers::Projector &projector = devices_.projector;
	drivers::Camera &camera = devices_.camera;
	if (int e = table.enable(true); e < 0)
		return deviceStatus(table, "enable", e);
	guard_.tableEnabled = true;
	if (options_.home) {
		if (options_.stage)
			options_.stage("homing", 0, options_.views);
		if (cancelled())
			return cancelStatus_;
		if (int e = table.home(); e < 0)
			return cancelled() ? cancelStatus_ : deviceStatus(table, "home", e);
	}
	if (int e = projector.open(); e < 0)
		return deviceStatus(projector, "open", e);
	guard_.projectorOpen = true;
	if (static_cast<int>(projector.mode().width) != patterns_.projectorWidth() ||
	    static_cast<int>(projector.mode().height) != patterns_.projectorHeight())
		return {StatusCode::InvalidArgument,
			"projector: the display is " + std::to_string(projector.mode().width) + "x" +
				std::to_string(projector.mode().height) + ", the patterns are for " +
				std::to_string(patterns_.projectorWidth()) + "x" + std::to_string(patterns_.projectorHeight())};
	if (int e = camera.open(options_.cameraFormat); e < 0)
		return deviceStatus(camera, "open", e);
	guard_.cameraOpen = true;
	r_.cameraFormat = camera.format();
	if (static_cast<int>(camera.format().width) != calibration_.camera.width ||
	    static_cast<int>(camera.format().height) != calibration_.camera.height)
		return {StatusCode::InvalidArgument,
			"camera: gives " + std::to_string(camera.format().width) + "x" +
				std::to_string(camera.format().height) + " frames, the calibration is for " +
				std::to_string(calibration_.camera.width) + "x" + std::to_string(calibration_.camera.height)};
	if (int e = camera.start(); e < 0)
		return deviceStatus(camera, "start", e);
	return {};
}

/* The patterns, rendered once. */
void SessionRun::renderPatterns()
{
	images_.resize(static_cast<size_t>(patterns_.frameCount()));
	for (int i = 0; i < patterns_.frameCount(); ++i)
		images_[i] = patterns_.render(i);
}

/* Exposure per relic, at view 0, locked for the scan; the brackets each view is captured at.
 * Off: nothing is moved or grabbed here. */
Status SessionRun::meter()
{
	if (!options_.meterExposure)
		return {};
	drivers::Turntable &table = devices_.turntable;
	if (options_.stage)
		options_.stage("metering", 0, options_.views);
	if (int e = table.rotateTo(0.0); e < 0)
		return deviceStatus(table, "rotate to view 0", e);
	if (Status st = meterRelic(devices_, patterns_, images_, calibration_, options_, table.positionRad(),
				   table.settledAtNs(), r_.exposure);
	    !st.ok())
		return st;
	const ExposureReport &x = r_.exposure;
	log::category("scan")->info(
		"scan: exposure {:.0f} us, gain {:.2f} (white p99 {:.0f} DN in {} mask pixels, {:.1f} % dark, "
		"{:.2f} % saturated; {} frames, {:.0f} ms); {} exposure(s) per view ({})",
		x.base.exposureUs, x.base.gain, x.levels.whiteP99, x.levels.pixels, 100 * x.levels.lowModulationFraction,
		100 * x.levels.saturatedFraction, x.meteringFrames, x.meteringMs, x.brackets.exposures.size(),
		x.brackets.reason);
	return {};
}

/* The views' loop: captured on the calling thread, reconstructed on the worker (or in turn,
 * without overlap), then the loop's timings. */
ViewsOutcome SessionRun::captureAndReconstruct()
{
	bracketed_ = sl::bracketFrames(patterns_);
	r_.framesGrabbedPerView =
		r_.framesPerView + static_cast<int>(bracketed_.size()) *
					   std::max(0, static_cast<int>(r_.exposure.brackets.exposures.size()) - 1);

	Reconstructor reconstructor(patterns_, calibration_, options_);
	ScanSessionTimings &tm = r_.timings;
	ViewWorker worker(reconstructor, options_, r_);
	worker.start();

	const auto tLoop = Clock::now();
	ViewsOutcome outcome;
	outcome.capture = captureViews(worker);
	if (worker.running()) {
		if (options_.stage && outcome.capture.ok())
			options_.stage("reconstructing", options_.views, options_.views);
		worker.finish();
	}
	outcome.worker = worker.status();
	tm.loopMs = msSince(tLoop);
	if (r_.lastFrame.time_since_epoch().count() != 0)
		tm.lastViewMs = msSince(r_.lastFrame);
	tm.overlapMs = std::max(0.0, tm.captureMs + tm.decodeMs + tm.triangulateMs - tm.loopMs);
	return outcome;
}

/* Each view in turn until one fails, the worker fails or the caller cancels: captured, then
 * handed to the worker (or reconstructed here, without overlap). */
Status SessionRun::captureViews(ViewWorker &worker)
{
	ScanSessionTimings &tm = r_.timings;
	Status captureStatus;
	for (int k = 0; k < options_.views && captureStatus.ok(); ++k) {
		if (worker.failed())
			break;
		if (cancelled()) {
			captureStatus = cancelStatus_;
			break;
		}
		if (options_.stage)
			options_.stage("capturing", k, options_.views);
		const auto tc = Clock::now();
		worker.noteHeld(+1);
		CapturedView v;
		v.index = k;
		captureStatus = captureView(v);
		if (!captureStatus.ok()) {
			worker.noteHeld(-1);
			break;
		}
		tm.captureMs += msSince(tc);
		if (!options_.overlap) {
			captureStatus = worker.process(v);
			continue;
		}
		if (!worker.handOver(v))
			break;
	}
	return captureStatus;
}

/* One view: the table turned there, every pattern's frame, then HDR's other exposures. */
Status SessionRun::captureView(CapturedView &v)
{
	drivers::Turntable &table = devices_.turntable;
	const int k = v.index;
	if (int e = table.rotateTo(2.0 * M_PI * k / options_.views); e < 0)
		return deviceStatus(table, "rotate to view " + std::to_string(k), e);
	v.turntableRad = table.positionRad(); // the step the table stands on, not the one asked
	/* The plate rings for a while after the move's last step: no frame exposed before it
	 * settled (the patterns are shown meanwhile; [turntable] settle_ms). */
	const int64_t settledAt = table.settledAtNs();
	Status st = captureFrames(v, settledAt);
	const auto tb = Clock::now();
	if (st.ok() && r_.exposure.brackets.exposures.size() > 1) {
		st = captureBrackets(devices_, images_, bracketed_, white_, black_, r_.exposure,
				     options_.exposureLimits.saturatedLevel, settledAt, options_.grabTimeoutNs, v);
	}
	r_.timings.bracketsMs += msSince(tb);
	return st;
}

/* Each pattern shown and the first frame exposed after it reached the screen (and after the
 * plate settled) grabbed, as grey (white and black also as captured). */
Status SessionRun::captureFrames(CapturedView &v, int64_t settledAt)
{
	drivers::Projector &projector = devices_.projector;
	drivers::Camera &camera = devices_.camera;
	const int k = v.index;
	v.frames.resize(images_.size());
	drivers::Frame frame;
	for (size_t i = 0; i < images_.size(); ++i) {
		if (cancelled())
			return cancelStatus_;
		const sl::Image &p = images_[i];
		const drivers::ImageView iv{static_cast<uint32_t>(p.width), static_cast<uint32_t>(p.height),
					    drivers::PixelFormat::Grey8, static_cast<uint32_t>(p.width), p.data.data()};
		int64_t shownAt = 0;
		if (int e = projector.show(iv, shownAt); e < 0)
			return deviceStatus(projector, "show pattern " + std::to_string(i), e);
		/* The first frame exposed after the pattern reached the screen. */
		if (int e = camera.grab(std::max(shownAt, settledAt), options_.grabTimeoutNs, frame); e < 0)
			return deviceStatus(camera, "grab view " + std::to_string(k) + " pattern " + std::to_string(i), e);
		if (frame.width != camera.format().width || frame.height != camera.format().height)
			return {StatusCode::Internal, "camera: a frame of another size than granted"};
		const Status st = frameToImages(frame, v.frames[i],
						static_cast<int>(i) == white_   ? &v.colour
						: static_cast<int>(i) == black_ ? &v.black
										: nullptr);
		r_.lastFrame = Clock::now();
		if (!st.ok())
			return st;
	}
	return {};
}

/* Devices down (the guard does it again harmlessly): the last view's frames are done. Then the
 * scan's status: a cancel first (a move ended by the caller's stop() reports ECANCELED: it is
 * the cancel), else the capture's failure, else the worker's; a failed scan keeps no views. */
void SessionRun::bringDown(ViewsOutcome outcome)
{
	auto log = log::category("scan");
	if (int e = devices_.camera.stop(); e < 0 && outcome.capture.ok() && outcome.worker.ok())
		outcome.capture = deviceStatus(devices_.camera, "stop", e);
	if (cancelled())
		r_.status = cancelStatus_;
	else if (!outcome.capture.ok())
		r_.status = outcome.capture;
	else if (!outcome.worker.ok())
		r_.status = outcome.worker;
	if (!r_.status.ok()) {
		if (isCancelled(r_.status))
			log->info("scan stopped: {}", r_.status.message());
		else
			log->error("scan stopped: {}", r_.status.message());
		r_.views.clear();
		return;
	}
	const ScanSessionTimings &tm = r_.timings;
	log->info("scan: {} views, capture {:.0f} ms, decode {:.0f} ms, triangulate {:.0f} ms, loop {:.0f} ms "
		  "(overlap {:.0f} ms), at most {} views in memory",
		  r_.views.size(), tm.captureMs, tm.decodeMs, tm.triangulateMs, tm.loopMs, tm.overlapMs, r_.peakViewsHeld);
}

} // namespace

ScanSessionResult runScanSession(const ScanDevices &devices, const sl::PatternSet &patterns,
				 const sl::Calibration &calibration, const ScanSessionOptions &options)
{
	ScanSessionResult r;
	SessionRun run(devices, patterns, calibration, options, r);
	if (r.status = run.checkInputs(); !r.status.ok())
		return r;
	r.framesPerView = patterns.frameCount();
	if (r.status = run.bringUp(); !r.status.ok())
		return r;
	run.renderPatterns();
	if (r.status = run.meter(); !r.status.ok())
		return r;
	run.bringDown(run.captureAndReconstruct());
	return r;
}

} // namespace relicscan::station
