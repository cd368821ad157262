#include "relicscan/drivers/settle_measure.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>

#include "relicscan/common/log.h"

namespace relicscan::drivers
{

namespace
{

double meanAbsDiff(const Frame &a, const Frame &b)
{
	if (a.data.size() != b.data.size() || a.data.empty())
		return 0.0;
	double s = 0.0;
	for (size_t i = 0; i < a.data.size(); ++i)
		s += std::abs(int(a.data[i]) - int(b.data[i]));
	return s / double(a.data.size());
}

} // namespace

SettleResult measureSettleTime(Turntable &table, Camera &camera, const SettleOptions &o)
{
	SettleResult r;
	auto failWith = [&](int error, std::string why) {
		r.status = error;
		r.message = std::move(why);
		log::category("turntable")->warn("settle time: {}", r.message);
		return r;
	};
	if (!table.enabled() || !camera.isStreaming())
		return failWith(-EPERM, "the table must be enabled and the camera streaming");
	if (int ret = table.rotateBy(o.moveRad); ret < 0)
		return failWith(ret, "the move: " + table.lastError());
	const int64_t end = table.lastMoveEndNs();
	const double fps = camera.format().fps > 0 ? camera.format().fps : 30.0;
	const auto period = int64_t(1e9 / fps);
	std::vector<Frame> frames;
	int64_t notBefore = end;
	for (;;) {
		Frame f;
		if (int ret = camera.grab(notBefore, o.grabTimeoutNs, f); ret < 0)
			return failWith(ret, "grabbing after the move: " + camera.lastError());
		notBefore = f.timestampNs + period / 2; // the next frame
		const bool last = f.timestampNs - end >= o.windowNs;
		frames.push_back(std::move(f));
		if (last)
			break;
	}
	if (frames.size() < 8)
		return failWith(
		    -EINVAL, "only " + std::to_string(frames.size()) + " frames in the window");
	const Frame &still = frames.back();
	for (size_t i = 0; i + 1 < frames.size(); ++i)
		r.diffs.push_back({frames[i].timestampNs - end, meanAbsDiff(frames[i], still)});
	const size_t n = r.diffs.size();
	for (size_t i = 0; i < n; ++i) {
		r.peakDiff = std::max(r.peakDiff, r.diffs[i].second);
		if (i >= n - n / 4)
			r.floorDiff = std::max(r.floorDiff, r.diffs[i].second);
	}
	if (r.floorDiff > r.peakDiff / 2 && r.peakDiff > o.minLevel)
		return failWith(-EAGAIN,
		    "did not settle within the window (the last quarter differs by "
			+ std::to_string(r.floorDiff) + ", the peak " + std::to_string(r.peakDiff)
			+ "): a longer window, or is the plate still moving?");
	r.threshold = std::max(o.minLevel, o.noiseFactor * r.floorDiff);
	size_t first = n; // the first frame after which none is above the threshold
	while (first > 0 && r.diffs[first - 1].second <= r.threshold)
		--first;
	r.settleNs = first < n ? std::max<int64_t>(0, r.diffs[first].first) : r.diffs.back().first;
	log::category("turntable")
	    ->info("settle time: {:.0f} ms after the move (differences peak {:.1f}, floor {:.2f}, "
		   "threshold {:.2f}; {} frames)",
		r.settleNs / 1e6, r.peakDiff, r.floorDiff, r.threshold, frames.size());
	return r;
}

} // namespace relicscan::drivers
