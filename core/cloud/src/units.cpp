#include "relicscan/cloud/units.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

namespace relicscan::cloud
{

bool parseLengthUnit(std::string_view name, LengthUnit &unit)
{
	if (name == "mm")
		unit = LengthUnit::Millimetre;
	else if (name == "cm")
		unit = LengthUnit::Centimetre;
	else if (name == "m")
		unit = LengthUnit::Metre;
	else
		return false;
	return true;
}

const char *lengthUnitName(LengthUnit unit)
{
	switch (unit) {
	case LengthUnit::Centimetre:
		return "cm";
	case LengthUnit::Metre:
		return "m";
	case LengthUnit::Millimetre:
		break;
	}
	return "mm";
}

double millimetresPer(LengthUnit unit)
{
	switch (unit) {
	case LengthUnit::Centimetre:
		return 10.0;
	case LengthUnit::Metre:
		return 1000.0;
	case LengthUnit::Millimetre:
		break;
	}
	return 1.0;
}

void scaleCloud(PointCloud &cloud, double factor)
{
	if (factor == 1.0)
		return;
	const float f = static_cast<float>(factor);
	for (auto &p : cloud.points)
		p *= f;
}

double cloudAcrossMm(const PointCloud &cloud)
{
	const size_t n = cloud.size();
	if (n == 0)
		return 0.0;
	constexpr size_t kSample = 20000;
	const size_t stride = (n + kSample - 1) / kSample;
	std::vector<float> v;
	v.reserve(n / stride + 1);
	double across = 0.0;
	for (int axis = 0; axis < 3; axis++) {
		v.clear();
		for (size_t i = 0; i < n; i += stride)
			if (std::isfinite(cloud.points[i][axis]))
				v.push_back(cloud.points[i][axis]);
		if (v.empty())
			continue;
		const size_t cut = v.size() / 1000;
		std::nth_element(v.begin(), v.begin() + cut, v.end());
		const float lo = v[cut];
		std::nth_element(v.begin(), v.end() - 1 - cut, v.end());
		const float hi = v[v.size() - 1 - cut];
		across = std::max(across, static_cast<double>(hi) - lo);
	}
	return across;
}

namespace
{

std::string lengthText(double mm)
{
	char buf[64];
	if (mm >= 1e6)
		std::snprintf(buf, sizeof(buf), "%.0f m", mm / 1000.0);
	else if (mm >= 1000.0)
		std::snprintf(buf, sizeof(buf), "%.3g m", mm / 1000.0);
	else
		std::snprintf(buf, sizeof(buf), "%.3g mm", mm);
	return buf;
}

const char *unitWords(LengthUnit unit)
{
	switch (unit) {
	case LengthUnit::Centimetre:
		return "centimetres";
	case LengthUnit::Metre:
		return "metres";
	case LengthUnit::Millimetre:
		break;
	}
	return "millimetres";
}

} // namespace

Status checkCloudExtent(const PointCloud &cloud, LengthUnit given)
{
	return checkExtent(cloudAcrossMm(cloud), given);
}

Status checkExtent(double across, LengthUnit given)
{
	if (across >= kRelicAcrossAtLeastMm && across <= kRelicAcrossAtMostMm)
		return {};
	/* The unit that brings it within a relic's sizes, nearest 100 mm (a pot) on a log scale. */
	const double inFile = across / millimetresPer(given);
	bool found = false;
	LengthUnit best = given;
	double bestScore = 0.0;
	for (LengthUnit u : {LengthUnit::Millimetre, LengthUnit::Centimetre, LengthUnit::Metre}) {
		const double mm = inFile * millimetresPer(u);
		if (u == given || !(mm >= kRelicAcrossAtLeastMm && mm <= kRelicAcrossAtMostMm))
			continue;
		const double score = std::abs(std::log10(mm / 100.0));
		if (!found || score < bestScore) {
			found = true;
			best = u;
			bestScore = score;
		}
	}
	const std::string size = "the cloud is " + lengthText(across) + " across";
	if (found)
		return {StatusCode::BadInput,
		    size + ": is it in " + unitWords(best) + "? use --units "
			+ lengthUnitName(best)};
	return {StatusCode::BadInput,
	    size + (across < kRelicAcrossAtLeastMm ? ", less than 1 mm," : ", more than 5 m,")
		+ " read in " + unitWords(given)
		+ ": check its units (--units mm|cm|m) and its stray points"};
}

} // namespace relicscan::cloud
