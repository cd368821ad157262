#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"
#include "relicscan/unfold/axis_estimation.h"
#include "relicscan/unfold/sherd_record.h"

namespace relicscan::unfold {

/* The guide curve of the rows (paper 3.3): the straight axis (Fig. 7; round relics), a B-spline
 * through the slices' centres (bent relics), or the paper's own reading of Fig. 18: the B-spline
 * of the prime meridian, split into equal steps of its parameter, each cross-section orthogonal
 * to its tangent there (centred where it meets the axis). */
enum class GuideMode { Axis, Centerline, Meridian };
/* Split points: equal steps along the guide (the paper), equal arcs of the meridian (bowls,
 * plates, flaring rims), or Auto: the meridian's when a quarter of the wall's profile or more
 * runs within 20 degrees of flat (chooseSplit), else the guide's. */
enum class SplitMode { Guide, Meridian, Auto };
enum class Method { Paper, Cylinder, Cone };

const char *guideModeName(GuideMode m);
const char *splitModeName(SplitMode m);
const char *methodName(Method m);
/* The mode of that name (the names above, as the CLI's options and the API's fields spell them);
 * nullopt for any other. */
std::optional<GuideMode> guideModeFromName(std::string_view name);
std::optional<SplitMode> splitModeFromName(std::string_view name);
std::optional<Method> methodFromName(std::string_view name);

struct UnfoldOptions {
	int rows = 20;                  // control grid sections along the guide (paper 3.3), 1..1000
	int cols = 36;                  // sections around, 3..3600
	GuideMode guide = GuideMode::Axis;
	SplitMode split = SplitMode::Auto;
	Method method = Method::Paper;
	double rotateDeg = 0.0;         // prime meridian angle, CCW seen from +Z, from +X (paper 3.6)
	double filterLo = 0.0;          // keep points with gamma in [filterLo, filterHi] (paper 3.5)
	double filterHi = 1.0;
	AxisOptions axis;               // auto, z, or given
	/* Turn the relic over after the axis is found (--flip): a sherd's up is not known from the
	 * scan (orientAxis in sherd_record.h: rim up, else the input's +Z). */
	bool flip = false;
	double epsMm = 0.0;             // meridian half-width; 0: derived from the point spacing
	int fourierOrder = 4;           // section radius as a Fourier series of the angle
	std::function<void(const char *stage)> progress; // called when a stage starts
};

/* Checks ranges; the message names the option. */
Status validateOptions(const UnfoldOptions &options);

/* Per cell stretch of the development: developed length over surface length of the cell's
 * mid-lines, along the row (u) and along the meridian (v). */
struct CellDistortion {
	float rowStretch = 1.0f;
	float meridianStretch = 1.0f;
};

struct DistortionSummary {
	double rowMax = 1.0, rowRms = 0.0;           // max stretch; rms of (stretch - 1)
	double meridianMax = 1.0, meridianRms = 0.0;
};

struct UnfoldResult {
	Status status;

	AxisResult axis;                // in input coordinates
	Orientation orientation = Orientation::Input; // which way up (orientAxis)
	double epsMm = 0.0;             // meridian half-width used
	size_t meridianPoints = 0;      // points in the meridian band (outer wall)
	double meanRadiusMm = 0.0;
	double pointSpacingMm = 0.0;

	int rows = 0, cols = 0;
	SplitMode split = SplitMode::Guide; // the split used (Auto resolved)
	/* (rows+1) x (cols+1) control points, row-major, input coordinates (column cols repeats 0). */
	std::vector<Eigen::Vector3d> controlPoints;
	/* The same in the aligned frame (axis = Z, meridian angle 0 = +X before rotation). */
	std::vector<Eigen::Vector3d> controlPointsAligned;
	/* Developed control points: for each grid node the developed (x, y), both for the side right
	 * of the meridian (positive x) and, for the seam column and beyond, the left side. */
	std::vector<Eigen::Vector2d> developedControlPoints; // (rows+1) x (cols+1), right side
	std::vector<Eigen::Vector2d> developedControlPointsLeft; // (rows+1) x (cols+1), left side
	int seamColumn = 0;             // cells j < seamColumn develop to the right, others left

	/* Per input point (same order as the cloud given). */
	std::vector<float> x, y, d;     // developed plane (mm) and signed distance D (mm)
	std::vector<float> gamma;       // |D| / Dmax, at most 1 (see gammaDmaxMm)
	std::vector<int32_t> cell;      // i * cols + j
	std::vector<uint8_t> kept;      // 1 where gamma is in the filter range
	size_t pointsKept = 0;
	double maxAbsD = 0.0;
	/* The relief without the grid: the signed distance (outward positive, mm) from each point to
	 * the smooth surface through the sections' robust fits (interpolated along the rows by a
	 * Catmull-Rom spline, along each section by the fit itself), so that the flat patches'
	 * chord sag does not show. Per input point. */
	std::vector<float> relief;
	double maxAbsRelief = 0.0;      // robust: the largest |relief| of the points on the outer wall
	/* The paper's Dmax of gamma (eq. 6): the largest |D| of the points on the outer wall (an
	 * inner wall, more than a wall gap inside the smooth surface, and the few farthest points,
	 * 1 in 20,000, are left out), so that one stray point or an inner wall does not set it. */
	double gammaDmaxMm = 0.0;
	double wallGapMm = 0.0;         // the gap that tells an inner wall (and appendages) from the wall
	/* What each point is: 0 the wall (developed), 1 the base (below the wall, facing along the
	 * axis: drawn in base.png, not in the development), 2 an appendage (a handle, lug or spout:
	 * left out of the meridian, the grid and the development), 3 an end inside the wall (a flat
	 * disc across the axis within the wall, not on its profile: a can's recessed lid, an inner
	 * floor; left out of the development; a recessed base is part 1), 4 a fragment's interior
	 * face and 5 its break faces (see face below: neither developed nor kept). Per input point. */
	std::vector<uint8_t> part;
	size_t appendagePoints = 0, basePoints = 0, endPoints = 0;
	std::vector<double> endLevelsMm; // the heights (along the axis) of the ends of part 3
	/* The base's points (part 1) seen along the axis from below, in mm: +x towards the prime
	 * meridian, +y a quarter turn clockwise from it (as seen from below). */
	std::vector<uint32_t> baseIndex;
	std::vector<float> baseX, baseY;

	std::vector<CellDistortion> distortion; // rows x cols
	DistortionSummary distortionSummary;

	/* A fragment (axis.fragment: the cloud covers less than three quarters of the circle about
	 * the axis, a sherd or a partial scan). Its faces are told apart about the axis
	 * (sherd_faces.h: the input's normals or else PCL's, unoriented, and the wall's sides): `face`
	 * per input point (Face: exterior, interior, break; empty for a whole vessel), and their
	 * counts. Only the exterior is developed here: the interior face is part 4, a break face
	 * part 5, neither developed nor kept. The prime meridian runs through the fragment's middle
	 * (the centre of its arc about the axis), the dial turns it from there: meridianDeg is its
	 * angle in the aligned frame (from its +X, counter-clockwise seen from +Z). */
	std::vector<uint8_t> face;
	size_t exteriorPoints = 0, interiorPoints = 0, breakPoints = 0;
	/* Per input point, on the exterior face of a fragment with both faces (NaN elsewhere): the
	 * wall's thickness there along the normal (mm), its relief less the interior's at the foot of
	 * its normal (both measured from the exterior's smooth surface along its normal; the
	 * interior's mean over cells of about two point spacings, bilinear between them). Empty
	 * without an interior face. */
	std::vector<float> thickness;
	double fragmentMiddleDeg = 0.0, meridianDeg = 0.0;
	/* The interior face developed on its own: a second unfolding of its points alone
	 * (interiorIndex: their indices in the cloud, in order; interior's per-point arrays follow
	 * it) about the same axis with the same meridian, rows, columns and filter. Seen from inside
	 * the vessel: its x is mirrored (x grows the other way round the axis than the exterior's),
	 * its D and relief are along the interior's own outward normal (out of the material, towards
	 * the axis). Null for a whole vessel, or a fragment with fewer than 100 interior points. */
	std::vector<uint32_t> interiorIndex;
	std::shared_ptr<const UnfoldResult> interior;

	std::map<std::string, double> timingsMs;
};

/* The unfolding with caches: the axis and the aligned cloud are kept across calls, the section
 * fits are kept per section height, so a new rotation, rows, columns or filter recomputes only
 * what depends on them (the web page's dial). */
class Unfolder
{
public:
	Unfolder();
	~Unfolder();
	Unfolder(const Unfolder &) = delete;
	Unfolder &operator=(const Unfolder &) = delete;

	/* Takes the cloud (millimetres); drops every cache. */
	void setCloud(cloud::PointCloud cloud);
	const cloud::PointCloud &cloud() const;

	UnfoldResult run(const UnfoldOptions &options);

private:
	struct Impl;
	static void developInterior(Impl &m, const UnfoldOptions &options, UnfoldResult &result);
	std::unique_ptr<Impl> impl_;
};

/* One call: unfold a cloud with the given options. */
UnfoldResult unfoldCloud(const cloud::PointCloud &cloud, const UnfoldOptions &options);

} // namespace relicscan::unfold
