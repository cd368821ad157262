#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>

#include "relicscan/drivers/image.h"
#include "relicscan/drivers/turntable.h"

namespace relicscan::drivers
{

/*
 * A plate that rings after a move: the image the camera sees is shifted sideways by a damped
 * oscillation of the time since the table's last move ended, amplitudePx * exp(-t / decayNs) *
 * cos(2 pi frequencyHz t). ringNs(thresholdPx) is when the envelope falls under thresholdPx, the
 * truth a settle measurement is held against. render() fills a Grey8 frame with a texture (stripes
 * 16 px across, shaded down the rows) shifted by the displacement at the frame's exposure start,
 * for a MockCamera generator.
 */
struct RingingPlate {
	double amplitudePx = 4.0;
	int64_t decayNs = 80'000'000;
	double frequencyHz = 12.0;

	double displacementPx(int64_t sinceMoveNs) const
	{
		if (sinceMoveNs < 0)
			return 0.0;
		const double t = double(sinceMoveNs) / 1e9;
		return amplitudePx * std::exp(-double(sinceMoveNs) / double(decayNs))
		    * std::cos(2.0 * std::numbers::pi * frequencyHz * t);
	}
	int64_t ringNs(double thresholdPx) const
	{
		return thresholdPx >= amplitudePx
		    ? 0
		    : int64_t(double(decayNs) * std::log(amplitudePx / thresholdPx));
	}
	void render(const Turntable &table, Frame &frame) const
	{
		const int64_t end = table.lastMoveEndNs();
		const double d = end ? displacementPx(frame.timestampNs - end) : 0.0;
		for (uint32_t y = 0; y < frame.height; ++y) {
			uint8_t *row = frame.row(y);
			const double shade = 0.6 + 0.4 * double(y) / double(frame.height);
			for (uint32_t x = 0; x < frame.width; ++x)
				row[x] = uint8_t(std::lround(128.0
				    + 100.0 * shade
					* std::sin(
					    2.0 * std::numbers::pi * (double(x) - d) / 16.0)));
		}
	}
};

} // namespace relicscan::drivers
