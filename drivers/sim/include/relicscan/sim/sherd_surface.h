#pragma once

#include <vector>

#include <Eigen/Core>

#include "relicscan/sim/relic_surface.h"
#include "relicscan/sim/scene.h"
#include "relicscan/sl/camera_model.h"

namespace relicscan::sim
{

/* The inner face's profile: the outer polyline (z, r) offset inward by thickness along its
 * normals (each segment's line moved, consecutive lines met at the new knots). */
std::vector<Eigen::Vector2d> sherdInnerProfile(
    const std::vector<Eigen::Vector2d> &outer, double thickness);

/* The sherd of SherdConfig as a closed solid in the turntable frame, for the rig's rays, and its
 * truth for tests (the faces, the axis). */
class SherdSurface
{
    public:
	enum class Face : uint8_t {
		Outer = 0,
		Inner,
		BreakLow,
		BreakHigh,
		BreakStart,
		BreakEnd,
		None
	};

	explicit SherdSurface(const SherdConfig &config, const RelicConfig &relic);

	/* First hit of o + t d (turntable frame, d unit) in (tMin, tMax): the sherd or its holder.
	 */
	bool intersect(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMin, double tMax,
	    SurfaceHit &hit, bool &holder) const;

	/* The turntable frame from the vessel's frame (its axis Z, the arc's middle at angle 0). */
	const sl::Pose &worldFromVessel() const { return worldFromVessel_; }
	/* Truth: the vessel's axis in the turntable frame (a point at the vessel's z = 0, unit
	 * direction of the vessel's +Z). */
	Eigen::Vector3d axisPoint() const { return worldFromVessel_.t; }
	Eigen::Vector3d axisDirection() const { return worldFromVessel_.R.col(2); }

	double outerRadius(double z) const { return eval(outer_, z); }
	double innerRadius(double z) const { return eval(inner_, z); }
	double halfArcRad() const { return halfArc_; }
	double z0() const { return z0_; }
	double z1() const { return z1_; }
	/* The holder's top (the sherd's lowest point) and its footprint's centre on the plate. */
	double holderTopMm() const { return holderTop_; }
	Eigen::Vector2d holderCentre() const { return holderCentre_; }

	/* Points on a face (turntable frame), one per cell of about spacingMm x spacingMm of its
	 * area (a cell's centre), for coverage against a reconstruction. */
	std::vector<Eigen::Vector3d> sampleFace(Face face, double spacingMm) const;
	/* Distance of p (turntable frame) to the solid's surface (approximately, exact near the
	 * faces away from the edges), and which face is nearest. */
	double distance(const Eigen::Vector3d &p, Face *face = nullptr) const;

    private:
	static double eval(
	    const std::vector<Eigen::Vector2d> &poly, double z, double *slope = nullptr);
	/* Nearest hit in the vessel's frame. */
	double hitVessel(const Eigen::Vector3d &o, const Eigen::Vector3d &d, double tMin,
	    double tMax, Face &face) const;
	double coneHits(const std::vector<Eigen::Vector2d> &poly, const Eigen::Vector3d &o,
	    const Eigen::Vector3d &d, double tMin, double tMax) const;
	bool inArc(double x, double y) const;
	bool inHeights(const Eigen::Vector3d &p) const; // between the bottom and top breaks' planes
	Eigen::Vector3d normalVessel(const Eigen::Vector3d &p, Face face) const;

	SherdConfig config_;
	RelicConfig relic_; // the outer face's albedo
	double relicZMax_ = 1.0;
	std::vector<Eigen::Vector2d> outer_, inner_; // (z, r) polylines
	double halfArc_ = 0.0, z0_ = 0.0, z1_ = 0.0;
	double tanLo_ = 0.0, tanHi_ = 0.0; // the breaks' slopes across the arc
	double zLoExt_ = 0.0, zHiExt_ = 0.0; // the heights the sloping breaks reach
	sl::Pose worldFromVessel_;
	Eigen::Vector3d boundCentre_ = Eigen::Vector3d::Zero(); // turntable frame
	double boundRadius_ = 0.0;
	double holderTop_ = 0.0;
	Eigen::Vector2d holderCentre_ = Eigen::Vector2d::Zero();
};

} // namespace relicscan::sim
