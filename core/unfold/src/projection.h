#pragma once

#include <algorithm>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "relicscan/unfold/prime_meridian.h"
#include "relicscan/unfold/unfold.h"
#include "development.h"

namespace relicscan::unfold {

/* The cross-sections (paper 3.3): origin on the guide, plane normal (the guide's tangent), and a
 * reference frame in which section angles are measured. */
struct Sections {
	std::vector<Eigen::Vector3d> origin, tangent, e1, e2;
	std::vector<double> meridianAngle; // angle of P_i0 in the section's reference frame
	size_t size() const { return origin.size(); }
};

struct Patch {
	/* Paper eq. (5): P(u, v) = (1-u)(1-v) P_(i+1)j + u(1-v) P_(i+1)(j+1) + (1-u)v P_ij + uv P_i(j+1),
	 * kept as P = c + u eu + v ev + uv k (the same surface, fewer operations per evaluation). */
	Eigen::Vector3d c, eu, ev, k;
	double twist; // |k|, mm: how far the patch is from a parallelogram
	Eigen::Vector3d outward; // the normal at the patch's centre, away from the guide (set by the caller)
	Patch(const Eigen::Vector3d &a, const Eigen::Vector3d &b, const Eigen::Vector3d &c0, const Eigen::Vector3d &e)
		: c(c0), eu(e - c0), ev(a - c0), k((b - a) - (e - c0)), twist(k.norm()), outward(Eigen::Vector3d::Zero())
	{
	}
	Eigen::Vector3d at(double u, double v) const { return c + u * eu + v * (ev + u * k); }
	Eigen::Vector3d du(double v) const { return eu + v * k; }
	Eigen::Vector3d dv(double u) const { return ev + u * k; }
	const Eigen::Vector3d &duv() const { return k; }
};

/* How far from the true foot a projection may stop, mm (float output keeps 1.5e-5 mm at 200 mm). */
constexpr double kFootToleranceMm = 1e-4;

/* Closest point of the (unclamped) bilinear patch to q by Newton's method from (u, v); false
 * when it did not converge. */
bool projectToPatch(const Patch &patch, const Eigen::Vector3d &q, double &u, double &v);

/* The rows x cols patches of the control grid P ((rows + 1) x (cols + 1), row-major), row by
 * row, each with its outward normal. */
std::vector<Patch> buildPatches(const std::vector<Eigen::Vector3d> &P, int rows, int cols);

/* Where a point lies along the meridian's profile (in the half-plane of radius and height about
 * the axis): a grid over (r, z) holding for each cell the nearest dense profile sample within
 * reach of it. Rows are then found by the profile's arc, not by height, where the profile runs
 * flat (a base, a bowl's floor, a shoulder) or turns back down (a rolled rim). */
struct ProfileLookup {
	std::vector<double> r, z, arc; // the dense profile
	double r0 = 0.0, z0 = 0.0, inv = 1.0;
	int nr = 0, nz = 0;
	std::vector<int32_t> nearest; // per cell, the sample; -1 out of reach

	/* p: the dense profile (aligned frame) in order, arcLength its cumulative arc length. */
	void build(const std::vector<Eigen::Vector3d> &p, const std::vector<double> &arcLength, double reachMm);
	/* The profile's height at arc length s. */
	double heightAt(double s) const
	{
		const size_t k = std::min(arc.size() - 1, static_cast<size_t>(std::lower_bound(arc.begin(), arc.end(), s) - arc.begin()));
		if (k == 0)
			return z[0];
		const double span = arc[k] - arc[k - 1], f = span > 0 ? (s - arc[k - 1]) / span : 0.0;
		return z[k - 1] + f * (z[k] - z[k - 1]);
	}
	/* The arc length of the foot of (rq, zq) on the profile; false out of reach. */
	bool arcOf(double rq, double zq, double &s) const
	{
		const int b = static_cast<int>((rq - r0) * inv), a = static_cast<int>((zq - z0) * inv);
		if (a < 0 || b < 0 || a >= nz || b >= nr)
			return false;
		const int32_t k = nearest[static_cast<size_t>(a) * nr + b];
		if (k < 0)
			return false;
		/* Along the sample's segment: the projection on the neighbouring samples. */
		const size_t ka = k > 0 ? k - 1 : 0, kb = std::min(r.size() - 1, static_cast<size_t>(k) + 1);
		const double tr = r[kb] - r[ka], tz = z[kb] - z[ka], len2 = tr * tr + tz * tz;
		double f = len2 > 0 ? ((rq - r[ka]) * tr + (zq - z[ka]) * tz) / len2 : 0.0;
		f = std::clamp(f, 0.0, 1.0);
		s = arc[ka] + f * (arc[kb] - arc[ka]);
		return true;
	}
};

/* The relief's smooth surface is tabulated per row at this many angles (and the first again). */
constexpr int kReliefAngles = 1024;

/* The grid the points are projected on, all in the aligned frame (the axis along Z); views of
 * what the grid stage made, which must outlive the call. */
struct ProjectionGrid {
	int rows = 0, cols = 0;
	const Sections *sections = nullptr;      // rows + 1
	std::span<const Patch> patches;          // rows x cols (buildPatches)
	const GridDevelopment *developed = nullptr;
	const PeerDevelopment *peers = nullptr;  // the method's developer when it is not the paper's
	/* The smooth surface of the relief: per row the radius at kReliefAngles + 1 angles from the
	 * row's meridian (reliefTable) and the same less the row's mean (shapeTable), and each row's
	 * position along the guide (rowPos). */
	std::span<const float> reliefTable, shapeTable;
	std::span<const double> rowPos;
	/* With ProjectionOptions::profileRows: the profile and each row's arc along it. */
	const ProfileLookup *lookup = nullptr;
	std::span<const double> rowArc;
	/* With ProjectionOptions::useProfile, per point: r - r0(z) and 1 / sqrt(1 + r0'(z)^2) of the
	 * robust profile r0 (Unfolder::Impl::prepareSmoothProfile). */
	std::span<const float> profileOff, profileInvNorm;
};

struct ProjectionOptions {
	Method method = Method::Paper;
	bool axisGuide = true;      // the sections are the planes z = origin.z across the straight axis
	bool profileRows = false;   // rows by the profile's arc (grid.lookup, grid.rowArc), not by height
	bool thetaIsAngle = false;  // cloud.theta is each point's angle in the sections' frame
	bool useProfile = false;    // relief from the robust profile and the rows' shape (grid.profileOff)
	/* relief from the robust profile alone, along its normal (grid.profileOff, profileInvNorm):
	 * the meridian guide, whose tilted sections' frame does not follow its rows. */
	bool reliefFromProfile = false;
};

/* Per point of the cloud, in its order. */
struct ProjectionResult {
	std::vector<float> x, y, d;     // developed plane (mm) and the signed distance D to the patch (mm)
	std::vector<float> relief;      // signed distance to the smooth surface (mm)
	std::vector<int32_t> cell;      // i * cols + j
	std::vector<uint8_t> beyondRows; // 1: the foot extrapolates past the first or last row
};

/* Every point projected onto its patch (paper 3.4) and developed with the grid (or by the peer
 * of options.method): its cell, developed (x, y), D and relief. A point's foot that falls beyond
 * the first or last row is extrapolated from the end row's patch and flagged in beyondRows.
 * reuse: a buffer whose memory beyondRows takes (a re-render touches no fresh memory). */
ProjectionResult projectPoints(const CylindricalCloud &cloud, const ProjectionGrid &grid,
			       const ProjectionOptions &options = {}, std::vector<uint8_t> reuse = {});

} // namespace relicscan::unfold
