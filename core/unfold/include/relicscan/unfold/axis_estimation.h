#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "relicscan/common/status.h"

namespace relicscan::unfold {

enum class AxisMode {
	Auto,   // estimate the symmetry axis
	GivenZ, // the Z axis through the origin, as it is (a station scan is in that frame)
	Given,  // the point and direction in AxisOptions
};

struct AxisResult {
	Status status;
	Eigen::Vector3d origin = Eigen::Vector3d::Zero(); // on the axis, level with the lowest point
	Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
	/* Robust radial scatter about the axis (1.4826 MAD of the radius within height slices),
	 * relative to the mean radius; 0 for a perfect surface of revolution. */
	double scatter = 0.0;
	/* The share of the points in the height slices that lie within the inlier band of their
	 * slice's section (radius + first and second harmonics of the angle, Huber-fitted; band 3
	 * robust sigmas, 2-5 % of the radius): handles, lids and ovality do not lower it as they
	 * raise the scatter. */
	double inlierShare = 0.0;
	double quality = 0.0;   // the inlier share (1 for a perfect surface of revolution)
	double meanRadius = 0.0;
	int slicesUsed = 0;
	/* Auto: the median over the slices of the section model's second harmonic over its radius
	 * (0.075 for a section 15 % out of round). */
	double ovality = 0.0;
	/* A fragment (a sherd, a partial scan): the cloud covers arcDeg of the circle about the axis
	 * (360 for a whole vessel), and the axis was fitted to its normals and profile, with these
	 * standard deviations: of the direction (degrees) and of the axis' position at the
	 * fragment's middle height (mm, across the axis). 0 when not estimated. */
	bool fragment = false;
	double arcDeg = 360.0;
	double sdDeg = 0.0;
	double sdMm = 0.0;
};

struct AxisOptions {
	AxisMode mode = AxisMode::Auto;
	Eigen::Vector3d point = Eigen::Vector3d::Zero();
	Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
	size_t samplePoints = 8000;   // points used by the estimation
	double maxScatter = 0.06;      // (kept for callers; the refusal is decided by minInlierShare)
	/* Auto: refuse ("not a relic of revolution") when fewer points than this share lie on round
	 * or oval cross-sections about the best axis. */
	double minInlierShare = 0.7;
	/* Auto: a cloud covering less than this share of the circle about the axis found is a
	 * fragment (a sherd), whose axis comes from its normals and profile instead. */
	double minCoverage = 0.75;
	/* Auto: the axis estimateAxis found earlier with these options on the same cloud (a caller
	 * that checked it, as the station's scan does to tell a sherd, passes it on): taken as it
	 * is, not searched for twice. */
	std::optional<AxisResult> found;
};

/* Finds (or checks) the axis of a relic of revolution. Auto: starts from each principal axis and
 * the input's Z, refines by fitting circles to height slices and a line through their centres,
 * and keeps the one with the largest inlier share (the input's Z when it fits as well); the
 * direction points the way the input's +Z does. The origin is moved along the axis to
 * the level of the lowest point. */
AxisResult estimateAxis(const std::vector<Eigen::Vector3f> &points, const AxisOptions &options = {});

/* The same, and, Auto, a fragment's axis where the cloud covers less than minCoverage of the
 * circle about the best axis of a whole vessel, or none fits (estimateSherdAxis: from the
 * points' normals, these when given, one per point, else estimated): fragment, arcDeg, sdDeg
 * and sdMm are set, or the status says the axis is not determined. */
AxisResult estimateAxis(const std::vector<Eigen::Vector3f> &points, const AxisOptions &options,
			const std::vector<Eigen::Vector3f> &normals);

/* Robust circle fit in the plane (algebraic start, geometric Gauss-Newton with Huber weights). */
struct CircleFit {
	bool ok = false;
	Eigen::Vector2d centre = Eigen::Vector2d::Zero();
	double radius = 0.0;
	double scatter = 0.0; // 1.4826 MAD of the radial residuals
};
CircleFit fitCircle(const std::vector<Eigen::Vector2d> &points);

/* A rotation whose third row is direction and whose first row is the input X made orthogonal
 * to it (Y if X is parallel): aligned = R * (p - origin). */
Eigen::Matrix3d alignedFrame(const Eigen::Vector3d &direction);

} // namespace relicscan::unfold
