#include "ends.h"

#include <algorithm>
#include <cmath>

#include "relicscan/common/log.h"
#include "relicscan/common/parallel.h"

namespace relicscan::unfold
{

namespace
{

auto logger = log::category("unfold.ends");

constexpr double kWallBandMm = 4.0; // how far the wall must go on below and above a disc
constexpr size_t kMaxLevels = 8;

/* The q-quantile of v (reordered). */
float quantile(std::vector<float> &v, double q)
{
	auto at = v.begin() + std::min(v.size() - 1, static_cast<size_t>(q * v.size()));
	std::nth_element(v.begin(), at, v.end());
	return *at;
}

/* The used points' heights in bins of a half spacing, an empty bin either side (no peak's window
 * is cut by the range's end). */
struct Histogram {
	float zLo = 0.0f;
	double bin = 0.0;
	int bins = 0;
	std::vector<uint32_t> count;

	double at(int b) const { return b >= 0 && b < bins ? count[b] : 0.0; }
	double window(int b) const { return at(b - 1) + at(b) + at(b + 1); }
};

/* False when the heights span nothing. */
bool heightHistogram(std::span<const float> z, std::span<const uint8_t> skip, const EndsOptions &options,
    Histogram &out)
{
	const size_t n = z.size();
	const bool haveSkip = skip.size() == n;
	auto used = [&](size_t k) { return !(haveSkip && skip[k]); };
	double bin = options.binMm > 0.0 ? options.binMm : std::max(0.1, 0.5 * options.spacingMm);
	float zLo = HUGE_VALF, zHi = -HUGE_VALF;
	if (options.zMax > options.zMin) {
		zLo = static_cast<float>(options.zMin);
		zHi = static_cast<float>(options.zMax);
	} else {
		for (size_t k = 0; k < n; k++)
			if (used(k)) {
				zLo = std::min(zLo, z[k]);
				zHi = std::max(zHi, z[k]);
			}
	}
	if (!(zHi > zLo))
		return false;
	bin = std::max(bin, (zHi - zLo) / 1e6);
	zLo -= static_cast<float>(bin);
	const int bins = static_cast<int>(std::floor((zHi - zLo) / bin)) + 2;
	/* Per chunk on all cores, then summed (the same counts in any order). */
	const float invBin = static_cast<float>(1.0 / bin);
	const size_t chunks = chunkCount(n, kPointChunk);
	std::vector<std::vector<uint32_t>> chunkCounts(chunks);
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		std::vector<uint32_t> &c = chunkCounts[ch];
		c.assign(bins, 0);
		for (size_t k = begin; k < end; k++)
			if (used(k))
				c[std::clamp(
				    static_cast<int>((z[k] - zLo) * invBin), 0, bins - 1)]++;
	});
	out.zLo = zLo;
	out.bin = bin;
	out.bins = bins;
	out.count.assign(bins, 0);
	for (const auto &c : chunkCounts)
		for (int q = 0; q < bins; q++)
			out.count[q] += c[q];
	return true;
}

/* Peaks: a local maximum of the three-bin window (a plateau's first bin: a disc without noise
 * fills one bin, so three windows tie) that stands well above the heights 2 to 8 mm around it;
 * the highest first, none within 2 mm of another. The bins chosen, lowest first. */
std::vector<int> peakBins(const Histogram &hist, double minContrast)
{
	const double bin = hist.bin;
	const int bins = hist.bins;
	const int near = static_cast<int>(std::ceil(2.0 / bin)),
		  far = static_cast<int>(std::ceil(8.0 / bin));
	std::vector<std::pair<double, int>> peaks;
	for (int b = 0; b < bins; b++) {
		const double w = hist.window(b);
		if (w < 100 || w <= hist.window(b - 1) || w < hist.window(b + 1))
			continue;
		double around = 0.0;
		int aroundBins = 0;
		for (int q = b - far; q <= b + far; q++)
			if (std::abs(q - b) >= near && q >= 0 && q < bins) {
				around += hist.at(q);
				aroundBins++;
			}
		if (aroundBins > 0 && w < minContrast * 3.0 * around / aroundBins)
			continue;
		peaks.emplace_back(w, b);
	}
	std::sort(peaks.begin(), peaks.end(), std::greater<>());
	std::vector<int> chosen;
	for (const auto &[w, b] : peaks)
		if (chosen.size() < kMaxLevels
		    && std::none_of(chosen.begin(), chosen.end(),
			[&](int c) { return std::abs(c - b) < near; }))
			chosen.push_back(b);
	std::sort(chosen.begin(), chosen.end());
	return chosen;
}

/* One peak after another: is it a disc inside the wall, and which points are its own. Holds the
 * points, the figures that do not change from peak to peak, and the buffers reused. */
struct DiscSearch {
	std::span<const float> r, theta, z;
	std::span<const uint8_t> skip;
	bool haveSkip;
	const EndsOptions &options;
	double spacing, bin;
	int sectors;
	double margin, clearlyInside, density;
	std::vector<uint32_t> nearby;
	std::vector<float> zs;
	std::vector<std::vector<float>> below, above;
	std::vector<float> wall;

	DiscSearch(std::span<const float> r_, std::span<const float> theta_, std::span<const float> z_,
	    std::span<const uint8_t> skip_, const EndsOptions &options_, double bin_)
		: r(r_), theta(theta_), z(z_), skip(skip_), haveSkip(skip_.size() == r_.size()),
		  options(options_), spacing(options_.spacingMm), bin(bin_),
		  sectors(options_.angleBins), margin(0.25 * spacing),
		  clearlyInside(std::max(2.0, 4.0 * spacing)), density(1.0 / (spacing * spacing)),
		  below(sectors), above(sectors), wall(sectors)
	{
	}

	bool used(size_t k) const { return !(haveSkip && skip[k]); }
	int sectorOf(size_t k) const
	{
		return std::clamp(
		    static_cast<int>((theta[k] + M_PI) / (2.0 * M_PI) * sectors), 0, sectors - 1);
	}

	/* The points not yet taken near the peak's height zc; the disc's height and thickness from
	 * those within 1 mm of it (the disc outnumbers the wall there): the median and 3.5 robust
	 * sigmas, at least a bin, at most 1 mm. False with fewer than 100 points there. */
	bool discHeight(double zc, const std::vector<uint8_t> &taken, EndLevel &level)
	{
		/* The level lies within 1 mm of the peak, its thickness at most 1 mm, the bands
		 * below and above it from gapZ (below) out to kWallBandMm beyond. */
		const double reach = 1.0 + std::max({3.0, 2.0 * spacing, 0.3}) + kWallBandMm;
		const size_t n = r.size();
		nearby.clear();
		for (size_t k = 0; k < n; k++)
			if (used(k) && std::abs(z[k] - zc) < reach && taken[k] == 0)
				nearby.push_back(static_cast<uint32_t>(k));
		zs.clear();
		for (uint32_t k : nearby)
			if (std::abs(z[k] - zc) < 1.0)
				zs.push_back(z[k]);
		if (zs.size() < 100)
			return false;
		level.z = quantile(zs, 0.5);
		for (float &v : zs)
			v = static_cast<float>(std::abs(v - level.z));
		level.halfThicknessMm = std::clamp(3.5 * 1.4826 * quantile(zs, 0.5), bin, 1.0);
		return true;
	}

	/* The wall below and above: per sector the 90th percentile of the radius in a band of 4 mm
	 * beyond the disc's thickness; over half the sectors on both sides, or it is not inside the
	 * wall (a base under the wall, a lid on top: the profile's own). The sectors without it take
	 * the mean; false when it is not inside. */
	bool wallAround(const EndLevel &level, float &wallMean)
	{
		const double gapZ = std::max({3.0 * level.halfThicknessMm, 2.0 * spacing, 0.3});
		for (int s = 0; s < sectors; s++) {
			below[s].clear();
			above[s].clear();
		}
		for (uint32_t k : nearby) {
			const double dz = z[k] - level.z;
			if (std::abs(dz) < gapZ || std::abs(dz) > gapZ + kWallBandMm)
				continue;
			(dz < 0 ? below : above)[sectorOf(k)].push_back(r[k]);
		}
		int covered = 0;
		double wallSum = 0.0;
		for (int s = 0; s < sectors; s++) {
			wall[s] = 0.0f;
			if (below[s].size() < 3 || above[s].size() < 3)
				continue;
			wall[s] = std::min(quantile(below[s], 0.9), quantile(above[s], 0.9));
			wallSum += wall[s];
			covered++;
		}
		if (2 * covered < sectors)
			return false;
		wallMean = static_cast<float>(wallSum / covered);
		for (int s = 0; s < sectors; s++)
			if (wall[s] == 0.0f)
				wall[s] = wallMean;
		return true;
	}

	/* The peak at bin b (the histogram starting at zLo): a disc inside the wall, its points
	 * marked id in taken; false when it is none. */
	bool find(int b, float zLo, uint8_t id, std::vector<uint8_t> &taken, EndLevel &level)
	{
		const double zc = zLo + (b + 0.5) * bin;
		if (!discHeight(zc, taken, level))
			return false;
		float wallMean = 0.0f;
		if (!wallAround(level, wallMean))
			return false;
		/* Does it meet the wall? Its rim: the largest radius of its points clearly inside.
		 */
		double gap = HUGE_VAL;
		size_t inside = 0;
		for (uint32_t k : nearby)
			if (std::abs(z[k] - level.z) <= level.halfThicknessMm) {
				const double in = wall[sectorOf(k)] - r[k];
				if (in > clearlyInside) {
					level.radiusMm
					    = std::max(level.radiusMm, static_cast<double>(r[k]));
					gap = std::min(gap, in);
					inside++;
				}
			}
		const double full
		    = M_PI * std::pow(std::max(0.0, wallMean - clearlyInside), 2) * density;
		if (inside < 100 || inside < options.minShare * full)
			return false;
		level.reachesWall = gap <= clearlyInside + 2.0 * spacing;
		/* Its points: nearer its plane than the wall (a quarter spacing towards the wall),
		 * or within two spacings of the rim of a disc that stops inside the wall. */
		for (uint32_t k : nearby) {
			const double dz = std::abs(z[k] - level.z);
			if (dz > level.halfThicknessMm)
				continue;
			const bool in = level.reachesWall ? wall[sectorOf(k)] - r[k] > dz - margin
							  : r[k] <= level.radiusMm + 2.0 * spacing;
			if (in) {
				taken[k] = id;
				level.points++;
			}
		}
		return true;
	}
};

} // namespace

EndsResult findInteriorEnds(std::span<const float> r, std::span<const float> theta,
    std::span<const float> z, std::span<const uint8_t> skip, const EndsOptions &options)
{
	EndsResult out;
	const size_t n = r.size();
	if (z.size() != n || theta.size() != n || !(options.spacingMm > 0.0)
	    || options.angleBins < 4)
		return out;
	Histogram hist;
	if (!heightHistogram(z, skip, options, hist))
		return out;
	const std::vector<int> chosen = peakBins(hist, options.minContrast);
	if (chosen.empty())
		return out;
	out.level.assign(n, 0);
	DiscSearch search(r, theta, z, skip, options, hist.bin);
	for (int b : chosen) {
		EndLevel level;
		const uint8_t id = static_cast<uint8_t>(out.levels.size() + 1);
		if (!search.find(b, hist.zLo, id, out.level, level))
			continue;
		logger->debug("an end inside the wall at z {:.3f} mm (+-{:.3f}): {} points out to "
			      "{:.1f} mm{}",
		    level.z, level.halfThicknessMm, level.points, level.radiusMm,
		    level.reachesWall ? ", meeting the wall" : "");
		out.levels.push_back(level);
	}
	if (out.levels.empty())
		out.level.clear();
	return out;
}

} // namespace relicscan::unfold
