#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace relicscan::unfold
{

/* The ends inside the wall: flat discs across the axis that lie within the wall, which goes on
 * below and above them (a can's recessed base and lid, a vessel's inner floor seen over its
 * rim). The prime meridian runs along the wall, so their points would otherwise be projected
 * onto the wall's rows at their height and drawn there, and they would pull the wall's fits in.
 * Found with the axis, before any fit: on the points' heights alone. */
struct EndsOptions {
	double spacingMm = 1.0; // the cloud's point spacing
	double binMm = 0.0; // the height histogram's bin (0: half a spacing, at least 0.1 mm)
	/* A disc holds at least this share of the points a full disc out to the wall would hold at
	 * the cloud's density (1 / spacing^2): a lid seen in part is still one. */
	double minShare = 0.05;
	/* ... and its window of three bins at least this many times the mean window of the heights
	 * 2 to 8 mm around it (a wall's points spread evenly over heights; a tenth of a lid of
	 * radius 43 mm over bins of 0.2 mm gives 4.6). */
	double minContrast = 2.0;
	int angleBins = 36; // the wall's radius around the disc, per sector
	/* The points' height range when the caller knows it (zMax > zMin), else found in a pass. */
	double zMin = 0.0, zMax = 0.0;
};

struct EndLevel {
	double z = 0.0; // the disc's height (the median of the points near the peak)
	double halfThicknessMm = 0.0; // |z - level| up to this belongs to it
	double radiusMm = 0.0; // the largest radius of its points
	bool reachesWall = false; // it meets the wall (a can's end), or stops inside it (a floor)
	size_t points = 0; // points assigned to it
};

struct EndsResult {
	std::vector<EndLevel> levels; // by height, lowest first
	/* Per point: 0 not an end, else 1 + the index of its level. */
	std::vector<uint8_t> level;
};

/* The discs among the points' cylindrical coordinates in the aligned frame (r, theta, z), with
 * the points to leave out (nonzero skip; may be empty). A peak of the heights is a disc inside
 * the wall when the wall goes on for 4 mm below and above it over half the circle at least; the
 * wall's radius there (per sector, the smaller of below and above: a step of the profile, a
 * shoulder, lies outside the narrower wall and is not an end). A point belongs to a disc when it
 * lies within the disc's thickness of its height and nearer its plane than the wall (a quarter
 * spacing towards the wall, the corner's uncertainty); for a disc that stops inside the wall,
 * within two spacings of its rim. */
EndsResult findInteriorEnds(std::span<const float> r, std::span<const float> theta,
    std::span<const float> z, std::span<const uint8_t> skip, const EndsOptions &options);

} // namespace relicscan::unfold
