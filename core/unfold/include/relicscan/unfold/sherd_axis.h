#pragma once

#include <array>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "relicscan/common/status.h"

namespace relicscan::unfold
{

/* The axis of a fragment of a vessel of revolution (a sherd), from its points and normals:
 * the normals of a surface of revolution all meet its axis, so the axis is first the line of the
 * linear line complex that the normals fit best (Pottmann and Randrup, "Rotational and helical
 * surface approximation for reverse engineering", Computing 60, 1998), then refined together with
 * the profile curve by the distance of each point to the profile at its place (as Willis and
 * Cooper do for sherds), each face (exterior, interior) with its own profile. The uncertainty is
 * a bootstrap over blocks of the fragment's surface. */
struct SherdAxisOptions {
	size_t samplePoints = 8000; // points used by the fit
	int bootstrap = 16; // replicates for the standard deviations (0: none)
	double jitterDeg
	    = 0.0; // each replicate starts this far off (sd, degrees; a quarter of it in mm)
	/* Cubic B-spline spans of each face's profile curve: at least profileSpans; up to
	 * maxProfileSpans (half as many again each step) where the profile's shape asks for them,
	 * by cross-validation across the arc (a carination's bend). */
	int profileSpans = 6;
	int maxProfileSpans = 72;
	/* Refuse ("not determined") when the standard deviations exceed these. */
	double maxSdDeg = 4.0;
	double maxSdShare = 0.08; // of the fragment's mean radius, for sdMm
	double minArcDeg = 15.0; // a piece covering less of the circle is too flat
	/* No vessel is wider: an axis farther from the fragment is not taken (a cylinder's piece
	 * also fits revolutions about axes far across it). */
	double maxRadiusMm = 1000.0;
	/* A level end (a rim's lip: a horizontal circle) sets the direction when its plane is
	 * within lipGateDeg of the profile's axis and its normal's sd at most lipMaxSdDeg. */
	double lipGateDeg = 8.0;
	double lipMaxSdDeg = 0.25;
	unsigned seed = 1;
	/* Without normals given: each sample point's normal from the plane through the points
	 * within this radius. */
	double normalRadiusMm = 2.5;
};

struct SherdAxisResult {
	Status status;
	Eigen::Vector3d point
	    = Eigen::Vector3d::Zero(); // on the axis, level with the fragment's middle
	Eigen::Vector3d direction
	    = Eigen::Vector3d::UnitZ(); // pointing the way the input's +Z does
	double sdDeg = 0.0; // of the direction
	double sdMm = 0.0; // of the axis' point at the fragment's middle, across the axis (RMS of
			   // both ways)
	double meanRadiusMm = 0.0;
	double residualMm = 0.0; // robust scatter of the points about their face's profile
	double pitchMm = 0.0; // the line complex's pitch (0 for a surface of revolution)
	double arcDeg = 0.0; // the arc the fragment covers about the axis
	double initialErrorDeg = 0.0; // the line complex's axis against the refined one
	size_t pointsUsed = 0;
	int levelEnds = 0; // the level ends (rims) that held the direction
	std::array<int, 2> profileSpans
	    = {0, 0}; // the exterior's and the interior's profile's spans
};

/* normals: one per point, unit length, their sign free (zero vectors are left out); or none,
 * and they are estimated (normalRadiusMm). */
SherdAxisResult estimateSherdAxis(const std::vector<Eigen::Vector3f> &points,
    const std::vector<Eigen::Vector3f> &normals, const SherdAxisOptions &options = {});

/* The line complex step alone: the axis whose lines the given normals (through their points)
 * meet best, by the smallest generalised eigenvector of the normals' Plucker coordinates; ok is
 * false when the normals do not determine one (all parallel: a flat piece). */
struct LineComplexAxis {
	bool ok = false;
	Eigen::Vector3d point
	    = Eigen::Vector3d::Zero(); // the axis' point nearest the points' centroid
	Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
	double pitchMm = 0.0;
	/* The axes of the other eigenvectors too, of the least squares and of the robust fit
	 * (point, direction): the refinement chooses among them. */
	std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> candidates;
};
LineComplexAxis fitLineComplexAxis(const std::vector<Eigen::Vector3d> &points,
    const std::vector<Eigen::Vector3d> &normals, const std::vector<double> &weights = {});

} // namespace relicscan::unfold
