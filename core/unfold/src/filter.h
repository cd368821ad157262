#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace relicscan::unfold
{

/* The projection filter (paper 3.5, eq. 6): gamma = min(1, |D| / Dmax) and the points kept, with
 * Dmax taken from the outer wall only, so that one stray point or an inner wall does not set it. */

struct FilterOptions {
	double lo = 0.0, hi = 1.0; // keep the points whose gamma lies in [lo, hi]
	/* A point more than this inside the smooth surface or its patch is not the outer wall (an
	 * inner wall, a lid) for the maxima. */
	double wallGapMm = 2.0;
};

struct FilterInput {
	std::span<const float> d; // D to the patches, per point (mm, outward positive)
	std::span<const float> relief; // the signed distance to the smooth surface
	std::span<const uint8_t> part; // UnfoldResult::part: only part 0 is developed
	std::span<const uint8_t> beyondRows; // the foot extrapolates past the first or last row
};

struct FilterResult {
	std::vector<float> gamma;
	std::vector<uint8_t> kept;
	size_t pointsKept = 0;
	double maxAbsD = 0.0; // over every point
	/* Over the outer wall (part 0, not more than a wall gap inside, its foot on the grid): past
	 * the farthest gammaLeftOut(n), the paper's Dmax; past the farthest 1 in 20,000, the
	 * relief's robust maximum (relief16's scale: a stray point there costs resolution only). */
	double gammaDmaxMm = 0.0;
	double maxAbsRelief = 0.0;
};

/* How many of the farthest points Dmax leaves out of n: 1 in 20,000, but at least 20 (at most
 * 1 in 25 of a small cloud), so that one stray point moves Dmax by one step of the distribution's
 * high tail at any size: the share a filter keeps by 0.18-0.48 % of the points on a half-normal
 * D of 50,000 to 500 points (leaving out the farthest 1 in 20,000 alone, 1.4 % at 50,000, and
 * below 20,000 points Dmax became the stray point's). The same as before from 400,000 on. */
inline size_t gammaLeftOut(size_t n)
{
	constexpr size_t kOneIn = 20000, kAtLeast = 20, kAtMostOneIn = 25;
	return std::max(n / kOneIn, std::min(kAtLeast, n / kAtMostOneIn));
}

FilterResult filterPoints(const FilterInput &input, const FilterOptions &options);

/* The rank-th largest |v[k]| over the k where use[k] is nonzero (0 when none; use empty: all). */
double kthLargestAbs(std::span<const float> v, std::span<const uint8_t> use, size_t rank);

} // namespace relicscan::unfold
