#include "relicscan/drivers/projector_latency.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <thread>

#include "relicscan/common/log.h"
#include "relicscan/drivers/clock.h"

namespace relicscan::drivers {

namespace {

const auto &logger()
{
	static const auto l = log::category("projector");
	return l;
}

/* Mean grey level of a frame (Grey16 scaled to 8 bits). */
double meanLevel(const Frame &f)
{
	if (f.data.empty())
		return 0.0;
	double sum = 0.0;
	if (f.format == PixelFormat::Grey16) {
		const auto *p = reinterpret_cast<const uint16_t *>(f.data.data());
		const size_t n = f.data.size() / 2;
		for (size_t i = 0; i < n; ++i)
			sum += p[i] / 257.0;
		return sum / double(n);
	}
	for (uint8_t v : f.data)
		sum += v;
	return sum / double(f.data.size());
}

/* The darkest row's mean: a rolling shutter lights rows one after the other, so a frame is lit
 * only when its last-lit row is. */
double darkestRow(const Frame &f)
{
	if (f.format != PixelFormat::Grey8 || f.height == 0)
		return meanLevel(f);
	double least = 1e9;
	for (uint32_t y = 0; y < f.height; ++y) {
		const uint8_t *r = f.row(y);
		double s = 0.0;
		for (uint32_t x = 0; x < f.width; ++x)
			s += r[x];
		least = std::min(least, s / double(f.width));
	}
	return least;
}

struct Shown {
	std::vector<uint8_t> pixels;
	ImageView view;
};

Shown fill(const DisplayMode &m, uint8_t level)
{
	Shown s;
	s.pixels.assign(size_t(m.width) * m.height, level);
	s.view = {m.width, m.height, PixelFormat::Grey8, m.width, s.pixels.data()};
	return s;
}

} // namespace

ProjectorLatencyResult measureProjectorLatency(Projector &projector, Camera &camera,
					       const ProjectorLatencyOptions &o)
{
	ProjectorLatencyResult r;
	auto failWith = [&](int error, std::string why) {
		r.status = error;
		r.message = std::move(why);
		logger()->warn("projector latency: {}", r.message);
		return r;
	};
	if (!projector.isOpen() || !camera.isStreaming())
		return failWith(-EPERM, "the projector must be open and the camera streaming");
	const int64_t saved = projector.latencyNs();
	projector.setLatencyNs(0); // measured from the flip itself
	struct Restore {
		Projector &p;
		int64_t v;
		~Restore() { p.setLatencyNs(v); }
	} restore{projector, saved};

	const Shown black = fill(projector.mode(), 0);
	const Shown white = fill(projector.mode(), 255);
	const double period = camera.format().fps > 0 ? 1e9 / camera.format().fps : 33e6;
	int64_t leastUpper = INT64_MAX, greatestUpper = INT64_MIN, leastLower = INT64_MAX, greatestLower = INT64_MIN;
	for (int trial = 0; trial < std::max(1, o.trials); ++trial) {
		int64_t t = 0;
		if (int ret = projector.show(black.view, t); ret < 0)
			return failWith(ret, "showing black: " + projector.lastError());
		Frame f;
		/* Let the black settle: grab until a frame began settleNs after the flip. */
		if (int ret = camera.grab(t + o.settleNs, o.grabTimeoutNs, f); ret < 0)
			return failWith(ret, "grabbing under black: " + camera.lastError());
		const double blackLevel = meanLevel(f);
		/* A different phase against the camera's frames each trial. */
		std::this_thread::sleep_for(std::chrono::nanoseconds(int64_t(period * trial / std::max(1, o.trials))));
		int64_t flip = 0;
		if (int ret = projector.show(white.view, flip); ret < 0)
			return failWith(ret, "showing white: " + projector.lastError());
		/* Every frame from the flip on, in order, until one is fully lit and the level stays. */
		struct Seen {
			int64_t start;
			double darkest;
			double mean;
		};
		std::vector<Seen> seen;
		for (;;) {
			if (int ret = camera.grab(flip - int64_t(period) * 2, o.grabTimeoutNs, f); ret < 0)
				return failWith(ret, "grabbing under white: " + camera.lastError());
			seen.push_back({f.timestampNs, darkestRow(f), meanLevel(f)});
			if (f.timestampNs > flip + o.maxLatencyNs)
				break;
			/* Three frames alike at the top: the white level. */
			const size_t n = seen.size();
			if (n >= 4 && seen[n - 1].start > flip && std::abs(seen[n - 1].mean - seen[n - 2].mean) < 2.0 &&
			    std::abs(seen[n - 2].mean - seen[n - 3].mean) < 2.0 && seen[n - 1].mean > blackLevel + o.minContrast)
				break;
		}
		const double whiteLevel = seen.back().mean;
		if (whiteLevel - blackLevel < o.minContrast)
			return failWith(-EIO, "the camera sees no difference between black (" + std::to_string(blackLevel) +
						      ") and white (" + std::to_string(whiteLevel) +
						      "): is it aimed at the projected area, the exposure manual?");
		const double litAt = blackLevel + o.litFraction * (whiteLevel - blackLevel);
		size_t k = 0;
		while (k < seen.size() && !(seen[k].start >= flip - int64_t(period) && seen[k].darkest >= litAt))
			++k;
		if (k == seen.size())
			return failWith(-ETIMEDOUT, "no frame fully lit within " + std::to_string(o.maxLatencyNs / 1'000'000) +
							    " ms of the flip");
		const int64_t upper = seen[k].start - flip;
		const int64_t lower = k > 0 ? seen[k - 1].start - flip : upper - int64_t(period);
		r.upperNs.push_back(upper);
		r.trialLowerNs.push_back(lower);
		leastUpper = std::min(leastUpper, upper);
		greatestUpper = std::max(greatestUpper, upper);
		leastLower = std::min(leastLower, lower);
		greatestLower = std::max(greatestLower, lower);
		r.blackLevel = blackLevel;
		r.whiteLevel = whiteLevel;
	}
	/* Each trial's light came in (lower, upper]: the bound for every trial is the largest upper
	 * one (the least upper bound would be early for a trial whose latency was longer). */
	r.jitterNs = std::max<int64_t>(0, greatestLower - leastUpper);
	r.consistent = r.jitterNs == 0;
	r.latencyNs = std::max<int64_t>(0, greatestUpper + std::max<int64_t>(0, o.marginNs));
	r.lowerNs = std::max<int64_t>(0, leastLower);
	logger()->info("projector latency: {:.1f} ms kept (the largest of {} trials' bounds {:.1f} ms + {:.1f} ms; "
		       "the light came after {:.1f} ms at the earliest; jitter at least {:.1f} ms)",
		       r.latencyNs / 1e6, r.upperNs.size(), greatestUpper / 1e6, std::max<int64_t>(0, o.marginNs) / 1e6,
		       r.lowerNs / 1e6, r.jitterNs / 1e6);
	return r;
}

} // namespace relicscan::drivers
