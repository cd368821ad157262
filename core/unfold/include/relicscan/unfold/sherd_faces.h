#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "relicscan/common/status.h"

namespace relicscan::unfold
{

/* Normals of a point cloud by the plane through each point's nearest neighbours (PCL's
 * estimation): unoriented (their sign is arbitrary), unit length; a point whose neighbours do not
 * span a plane gets the zero vector. */
struct NormalOptions {
	int neighbours = 16;
};
std::vector<Eigen::Vector3f> estimateNormals(
    const std::vector<Eigen::Vector3f> &points, const NormalOptions &options = {});

/* The faces of a fragment of a wall of revolution. */
enum class Face : uint8_t {
	Exterior = 0, // normals away from the axis (down, under a floor)
	Interior = 1, // normals towards it (up, over a floor)
	Break = 2, // the broken edges: normals along the section's tangent or along the wall
};

struct FaceOptions {
	/* The half-width (mm) of the neighbourhood, in the profile's half-plane, over which the
	 * wall's direction and middle are fitted: it must reach across the wall (at least its
	 * thickness). */
	double neighbourhoodMm = 12.0;
	/* A point is a break face when its normal's component along the wall's normal is below this
	 * (cos 60 degrees). */
	double faceCos = 0.5;
	/* Two faces are told apart when the points lie at least this far (mm, median) to either
	 * side of the wall's middle with a gap between them; else the cloud is one face. */
	double minHalfThicknessMm = 0.8;
	/* Oriented normals (out of the material, as a mesh's or a scanner's): their sign tells a
	 * face; unoriented ones (estimateNormals) leave it to the geometry. */
	bool normalsOriented = false;
};

struct FaceResult {
	Status status;
	std::vector<uint8_t> face; // Face per point
	size_t exterior = 0, interior = 0, breaks = 0;
	bool twoFaces = false; // both the exterior and the interior are in the cloud
	double thicknessMm
	    = 0.0; // the median distance between them along the wall's normal (0: one face)
	/* Per point, the signed distance (mm) from the wall's local middle along its normal,
	 * positive towards the interior side (the figure the faces are told by). */
	std::vector<float> offsetMm;
};

/* Tells the exterior, interior and break faces of a fragment about the given axis (origin on it,
 * direction: the vessel's up). The wall's direction at each place of the profile's half-plane
 * (r, z) is the dominant normal there (break faces are the minority); the interior side is the
 * one towards the axis where the wall stands, and up where it lies flat (a floor, a plate). */
FaceResult classifyFaces(const std::vector<Eigen::Vector3f> &points,
    const std::vector<Eigen::Vector3f> &normals, const Eigen::Vector3d &axisOrigin,
    const Eigen::Vector3d &axisDirection, const FaceOptions &options = {});

} // namespace relicscan::unfold
