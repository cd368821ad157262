#include "parts.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "relicscan/common/parallel.h"

namespace relicscan::unfold
{

Parts assignParts(const CylindricalCloud &cloud, std::span<const EndLevel> ends,
    std::span<float> relief, const PartsOptions &options)
{
	Parts out;
	const size_t n = cloud.size();
	if (relief.size() != n)
		return out;
	out.part.resize(n);
	const bool haveFlags = cloud.appendage.size() == n;
	std::vector<size_t> chunkApp(chunkCount(n, kPointChunk), 0);
	forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
		uint8_t *__restrict part = out.part.data();
		if (haveFlags) {
			const uint8_t *__restrict app = cloud.appendage.data();
			size_t count = 0;
			for (size_t k = begin; k < end; k++) {
				part[k] = app[k] == 0 ? uint8_t(0)
				    : app[k] == 1     ? uint8_t(2)
						      : uint8_t(3);
				count += app[k] == 1;
			}
			chunkApp[ch] = count;
		} else {
			std::fill(part + begin, part + end, uint8_t(0));
		}
	});
	out.appendagePoints = std::accumulate(chunkApp.begin(), chunkApp.end(), size_t(0));

	/* The base on the profile: its points' relief is their height below it. */
	if (options.baseOnProfile && options.lookup) {
		const ProfileLookup &lookup = *options.lookup;
		/* The spline rounds the corner, so the foot on it of a base point near the corner
		 * may lie past wallStartArc: with the corner known, the side of the bisector
		 * decides. */
		const Eigen::Vector2d bisector
		    = (options.cornerBaseDir - options.cornerWallDir).normalized();
		/* The base's edge is the corner to within the axis's error and the corner's fit (a
		 * quarter of the point spacing): the points that close to it are the base's (a wall
		 * point that close is at most that far up the first row). */
		const double cornerMargin = 0.25 * options.spacingMm;
		std::vector<size_t> chunkBase(chunkCount(n, kPointChunk), 0);
		forChunks(n, kPointChunk, [&](size_t begin, size_t end, size_t ch) {
			for (size_t k = begin; k < end; k++) {
				double along;
				if (cloud.z[k] > options.zTop || out.part[k] != 0
				    || !lookup.arcOf(cloud.r[k], cloud.z[k], along))
					continue;
				if (options.haveCorner ? (Eigen::Vector2d(cloud.r[k], cloud.z[k])
							     - options.cornerRZ)
							     .dot(bisector)
					    <= -cornerMargin
						       : along >= options.wallStartArc)
					continue;
				out.part[k] = 1;
				relief[k] = static_cast<float>(lookup.heightAt(along) - cloud.z[k]);
				chunkBase[ch]++;
			}
		});
		out.basePoints = std::accumulate(chunkBase.begin(), chunkBase.end(), size_t(0));
	}

	/* The ends inside the wall (found with the axis: a can's recessed base and lid, an inner
	 * floor). */
	if (!ends.empty() && haveFlags) {
		const bool endIsBase
		    = out.basePoints == 0 && ends[0].z < 0.5 * (cloud.zMin + cloud.zMax);
		for (size_t k = 0; k < n; k++) {
			const uint8_t a = cloud.appendage[k];
			if (a < 2 || static_cast<size_t>(a - 2) >= ends.size())
				continue;
			const double dz = cloud.z[k] - ends[a - 2].z;
			if (a == 2 && endIsBase) {
				out.part[k] = 1;
				relief[k] = static_cast<float>(-dz);
				out.basePoints++;
			} else {
				relief[k] = static_cast<float>(dz);
				out.endPoints++;
			}
		}
		for (size_t l = endIsBase ? 1 : 0; l < ends.size(); l++)
			out.endLevelsMm.push_back(ends[l].z);
	}

	/* The base looking along the axis from below: the meridian's direction to the right. */
	if (out.basePoints > 0) {
		const double c = std::cos(options.angleRad), sn = std::sin(options.angleRad);
		out.baseIndex.reserve(out.basePoints);
		for (size_t k = 0; k < n; k++)
			if (out.part[k] == 1) {
				out.baseIndex.push_back(static_cast<uint32_t>(k));
				out.baseX.push_back(
				    static_cast<float>(cloud.x[k] * c + cloud.y[k] * sn));
				out.baseY.push_back(
				    static_cast<float>(cloud.y[k] * c - cloud.x[k] * sn));
			}
	}
	return out;
}

} // namespace relicscan::unfold
