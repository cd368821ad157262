#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"
#include "relicscan/unfold/axis_estimation.h"

namespace relicscan::unfold
{

/* The pottery record of a sherd or a vessel (issue 19, items 4 and 5): its section in the
 * profile's half-plane (r, z) about the axis, the exterior and interior profile lines, the rim
 * and its diameter, the share of the rim preserved (EVE), the wall's thickness. The drawing is
 * profile_drawing.h; the orientation (rim up) is orientAxis below.
 *
 * How the section is found. The points (all of a fragment's, collapsed about the axis: it is of
 * revolution; of a whole vessel, those within a band about the prime meridian) are put in the
 * half-plane (r, z). A line along the wall is walked through the exterior face's points (a
 * thin curve): a disc of 3 mm about the current place, the principal direction and the centroid
 * of the points in it, a step of half the radius along it, re-centred across it; both ways from
 * the point nearest the section's centroid until the disc's centroid stops advancing (an end).
 * (Without faces, for the orientation, the line is walked through all points with a disc of 1.3 x
 * the wall's thickness, measured on a first walk with a wider one.) Each point gets its arc s
 * along that line (the end segments extended) and its signed offset d across it. Per step of s (0.5
 * mm), the exterior's points (classifyFaces) within 3 robust sigmas of their median offset give the
 * exterior line's sample (their mean position), the interior's likewise; each line's end samples
 * reach on to its face's farthest points (at most a step); the break lines join the two lines'
 * ends.
 *
 * How the rim is found. A rim is the finished edge of the wall: the profile's end that is its
 * topmost point (within the tolerance), the wall ending there, and an edge that is a horizontal
 * circle about the axis: per 2-degree bin of the angle about the axis, the farthest arc s that
 * the bin's points reach is the same (within the tolerance) over at least max(10 degrees, a
 * quarter of the fragment's arc), at a radius of at least 5 mm (not the base's centre). A
 * break's edge wanders up and down along the arc; a rim's does not. The rim's arc is the
 * angular extent of the points at the edge of the longest run of bins that reach it (gaps of up
 * to two bins, a chip out of the lip, do not end a run), so EVE = arc / 360. Its radius is the
 * exterior line's at that end (the outer edge of the lip, as a rim chart reads it). */
struct RecordOptions {
	/* Points within this many degrees of the prime meridian make the section; 0: automatic
	 * (all points of a fragment, whose arc is under 330 degrees; 5 degrees of a whole vessel,
	 * widened until 2000 points qualify). */
	double bandDeg = 0.0;
	double meridianDeg = 0.0; // the prime meridian's angle in the axis' aligned frame
	double stepMm = 0.5; // the profile lines' sample spacing along the profile
	double rimToleranceMm = 1.0; // how level and round the rim's edge must be
	double minRimArcDeg = 10.0;
	double minRimArcShare = 0.25; // of the fragment's arc
	double minRimRadiusMm = 5.0;
	/* The section's points at most (an even subsample beyond: their normals cost most); the
	 * arc, a whole vessel's meridian band and its rim use up to 4 x as many. */
	size_t maxPoints = 50000;
};

struct SherdRecord {
	Status status;
	/* The profile lines in (r, z) of the axis' aligned frame, each ordered from the profile's
	 * lower end to its upper end (along the wall's middle line). interior is empty when the
	 * cloud has one face (the outer wall of a whole vessel scanned from outside). */
	std::vector<Eigen::Vector2d> exterior, interior;
	bool twoFaces = false;
	bool fragment = false; // covers under 330 degrees about the axis
	double arcDeg = 360.0; // the arc the points cover about the axis (360 - the largest gap)
	double zMinMm = 0.0, zMaxMm = 0.0; // the section's extent along the axis
	double heightMm = 0.0;
	double thicknessMinMm = 0.0, thicknessMedianMm = 0.0, thicknessMaxMm = 0.0; // two faces
	size_t faceCounts[3] = {0, 0, 0}; // exterior, interior, break (points)
	size_t pointsUsed = 0; // points that made the section (the band's of a whole vessel)
	/* The rim, when the profile's top end is one. */
	bool rim = false;
	double rimRadiusMm = 0.0, rimZMm = 0.0; // the lip's outer edge
	double rimDiameterMm = 0.0, rimDiameterSdMm = 0.0;
	double rimArcDeg = 0.0, rimEve = 0.0;
	/* A rim at the profile's bottom end (the sherd lies upside down about this axis). */
	bool rimAtBottom = false;
};

/* The record of a cloud about its axis (origin on it, direction up). faces: Face per point
 * (sherd_faces.h) when known, else the faces are told here by classifyFaces (with the cloud's
 * normals when it has them, taken as oriented out of the material, else with unoriented ones from
 * the plane through each point's 16 nearest neighbours, as PCL estimates them but without PCL,
 * which `relicscan unfold` does not load). part: the
 * unfolding's part per point (2 appendages and 3 ends inside the wall are left out), or null. */
SherdRecord recordSherd(const cloud::PointCloud &cloud, const AxisResult &axis,
    const std::vector<uint8_t> *faces = nullptr, const std::vector<uint8_t> *part = nullptr,
    const RecordOptions &options = {});

/* The orientation the development uses (metadata's "orientation"). */
enum class Orientation : uint8_t {
	Input, // the input's +Z (the axis as estimated or given)
	Rim, // the rim is up: a fragment with a rim at its top, or turned over when it was at the
	     // bottom
	Flipped, // --flip: turned over from what would have been used
};
const char *orientationName(Orientation o);

/* The axis stage's decision: a fragment (under 330 degrees) with a rim at the bottom of its
 * profile and none at the top is turned rim up; a whole vessel and a fragment without a rim keep
 * the input's +Z; flip turns the result over. Turning keeps the axis' line: the direction is
 * negated and the origin moved to the lowest point along the new direction. */
Orientation orientAxis(const std::vector<Eigen::Vector3f> &points, AxisResult &axis, bool flip,
    const RecordOptions &options = {});

} // namespace relicscan::unfold
