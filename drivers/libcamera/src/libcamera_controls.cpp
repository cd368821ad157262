#include "libcamera_controls.h"

#include <algorithm>
#include <cerrno>

#include <libcamera/control_ids.h>

namespace relicscan::drivers {

namespace lc = libcamera;

std::vector<std::string> applyLcControls(lc::ControlList &list, const LcControls &c,
					 const lc::ControlInfoMap *supported)
{
	std::vector<std::string> missing;
	auto has = [&](const lc::ControlId &id) {
		/* By ControlId: ControlInfoMap::count(unsigned) counts in its id map, which is every
		 * control there is (controls::controls) for the pipelines that pass that one. */
		if (!supported || supported->find(&id) != supported->end())
			return true;
		missing.push_back(id.name());
		return false;
	};
	if (c.aeEnable && has(lc::controls::AeEnable))
		list.set(lc::controls::AeEnable, *c.aeEnable);
	if (c.exposureUs && has(lc::controls::ExposureTime))
		list.set(lc::controls::ExposureTime, *c.exposureUs);
	if (c.analogueGain && has(lc::controls::AnalogueGain))
		list.set(lc::controls::AnalogueGain, *c.analogueGain);
	if (c.awbEnable && has(lc::controls::AwbEnable))
		list.set(lc::controls::AwbEnable, *c.awbEnable);
	if (c.colourGains && has(lc::controls::ColourGains)) {
		const float gains[2] = {c.colourGains->first, c.colourGains->second};
		list.set(lc::controls::ColourGains, lc::Span<const float, 2>(gains));
	}
	if (c.frameDurationUs && has(lc::controls::FrameDurationLimits)) {
		const int64_t limits[2] = {*c.frameDurationUs, *c.frameDurationUs};
		list.set(lc::controls::FrameDurationLimits, lc::Span<const int64_t, 2>(limits));
	}
	return missing;
}

LcOutcome lcOutcome(lc::Request::Status request, std::optional<lc::FrameMetadata::Status> buffer)
{
	LcOutcome o;
	o.cancelled = request == lc::Request::RequestCancelled;
	if (buffer && *buffer != lc::FrameMetadata::FrameSuccess) {
		o.cancelled = true;
		o.error = *buffer == lc::FrameMetadata::FrameError;
	}
	return o;
}

Result<LcMapping> lcMapping(const std::vector<LcPlane> &planes)
{
	using R = Result<LcMapping>;
	if (planes.empty())
		return R::failure(-EINVAL, "a buffer without planes");
	LcMapping m;
	m.dataOffset = size_t(planes[0].offset);
	for (size_t p = 0; p < planes.size(); ++p) {
		if (planes[p].length == 0)
			return R::failure(-EINVAL, "plane " + std::to_string(p) + " is empty");
		if (planes[p].fd != planes[0].fd)
			return R::failure(-ENOTSUP, "plane " + std::to_string(p) + " is in another dmabuf");
		if (p > 0 && planes[p].offset != planes[p - 1].offset + planes[p - 1].length)
			return R::failure(-ENOTSUP, "plane " + std::to_string(p) + " does not follow plane " +
							    std::to_string(p - 1) + " (offset " +
							    std::to_string(planes[p].offset) + ")");
		m.length = std::max<size_t>(m.length, size_t(planes[p].offset + planes[p].length));
	}
	return m;
}

} // namespace relicscan::drivers
