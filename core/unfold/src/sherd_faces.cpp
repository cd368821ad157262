#include "relicscan/unfold/sherd_faces.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "relicscan/unfold/axis_estimation.h"
#include "robust.h"

namespace relicscan::unfold
{

namespace
{

/* A point in the profile's half-plane with its normal's components there. */
struct HalfPlanePoint {
	double r, z; // position
	double nr, nz, nt; // normal: radial, axial, along the section's tangent
};

struct Cell {
	Eigen::Matrix2d tensor = Eigen::Matrix2d::Zero(); // sum of m m^T of the in-plane normals
	std::vector<uint32_t> members;
	Eigen::Vector2d wallNormal = Eigen::Vector2d::Zero(); // towards the interior side
	bool ok = false;
};

/* The cloud in the profile's half-plane, with its extent. */
struct HalfPlane {
	std::vector<HalfPlanePoint> points;
	double rMin = 1e300, rMax = -1e300, zMin = 1e300, zMax = -1e300;
};

HalfPlane toHalfPlane(const std::vector<Eigen::Vector3f> &points,
    const std::vector<Eigen::Vector3f> &normals, const Eigen::Vector3d &axisOrigin,
    const Eigen::Vector3d &axisDirection)
{
	const size_t n = points.size();
	const Eigen::Matrix3d R = alignedFrame(axisDirection.normalized());
	HalfPlane half;
	std::vector<HalfPlanePoint> &hp = half.points;
	hp.resize(n);
	for (size_t i = 0; i < n; i++) {
		const Eigen::Vector3d a = R * (points[i].cast<double>() - axisOrigin);
		const Eigen::Vector3d m = R * normals[i].cast<double>();
		const double r = std::hypot(a.x(), a.y());
		const double c = r > 0 ? a.x() / r : 1.0, s = r > 0 ? a.y() / r : 0.0;
		hp[i] = {r, a.z(), m.x() * c + m.y() * s, m.z(), -m.x() * s + m.y() * c};
		half.rMin = std::min(half.rMin, r);
		half.rMax = std::max(half.rMax, r);
		half.zMin = std::min(half.zMin, a.z());
		half.zMax = std::max(half.zMax, a.z());
	}
	return half;
}

/* Cells of half the neighbourhood over the half-plane, row k (z) by column i (r). */
struct Grid {
	double rMin = 0.0, zMin = 0.0, h = 0.0;
	int nr = 1, nz = 1;
	std::vector<Cell> cells;

	int cellOf(const HalfPlanePoint &p) const
	{
		const int i = std::clamp(static_cast<int>((p.r - rMin) / h), 0, nr - 1);
		const int k = std::clamp(static_cast<int>((p.z - zMin) / h), 0, nz - 1);
		return k * nr + i;
	}
};

void binPoints(Grid &grid, const std::vector<HalfPlanePoint> &hp)
{
	for (size_t i = 0; i < hp.size(); i++) {
		Cell &c = grid.cells[grid.cellOf(hp[i])];
		const Eigen::Vector2d m(hp[i].nr, hp[i].nz);
		c.tensor += m * m.transpose();
		c.members.push_back(static_cast<uint32_t>(i));
	}
}

/* The wall's normal per cell: the dominant in-plane normal over the cells about it, turned
 * towards the interior side: towards the axis where the wall stands (|n_r| >= 0.2), up
 * where it lies flat. */
void fitWallNormals(Grid &grid)
{
	const int nr = grid.nr, nz = grid.nz;
	std::vector<Cell> &cells = grid.cells;
	for (int k = 0; k < nz; k++)
		for (int i = 0; i < nr; i++) {
			Cell &c = cells[k * nr + i];
			if (c.members.empty())
				continue;
			Eigen::Matrix2d t = Eigen::Matrix2d::Zero();
			for (int dk = -2; dk <= 2; dk++)
				for (int di = -2; di <= 2; di++) {
					const int kk = k + dk, ii = i + di;
					if (kk >= 0 && kk < nz && ii >= 0 && ii < nr)
						t += cells[kk * nr + ii].tensor;
				}
			Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(t);
			Eigen::Vector2d e = eig.eigenvectors().col(1);
			if (!(eig.eigenvalues()(1) > 0.0))
				continue;
			if (std::abs(e.x()) >= 0.2 ? e.x() > 0.0 : e.y() < 0.0)
				e = -e;
			c.wallNormal = e;
			c.ok = true;
		}
}

/* Break faces by their normal: marks them in `face`, returns 1 for the face points. */
std::vector<uint8_t> markBreaks(const Grid &grid, const std::vector<HalfPlanePoint> &hp,
    double faceCos, std::vector<uint8_t> &face)
{
	const size_t n = hp.size();
	std::vector<uint8_t> isFace(n, 0);
	for (size_t i = 0; i < n; i++) {
		const Cell &c = grid.cells[grid.cellOf(hp[i])];
		const double along = c.ok
		    ? std::abs(hp[i].nr * c.wallNormal.x() + hp[i].nz * c.wallNormal.y())
		    : 0.0;
		isFace[i] = c.ok && along >= faceCos;
		if (!isFace[i])
			face[i] = static_cast<uint8_t>(Face::Break);
	}
	return isFace;
}

/* Each point's offset from the wall's middle: a quadratic d(u) through the face points about
 * each cell (u along the wall, d along its normal). */
void fitMiddle(const Grid &grid, const std::vector<HalfPlanePoint> &hp,
    const std::vector<uint8_t> &isFace, std::vector<float> &offsetMm)
{
	const int nr = grid.nr, nz = grid.nz;
	const double rMin = grid.rMin, zMin = grid.zMin, h = grid.h;
	const std::vector<Cell> &cells = grid.cells;
	for (int k = 0; k < nz; k++)
		for (int i = 0; i < nr; i++) {
			const Cell &c = cells[k * nr + i];
			if (!c.ok)
				continue;
			const Eigen::Vector2d e = c.wallNormal, t(-e.y(), e.x());
			const Eigen::Vector2d centre(rMin + (i + 0.5) * h, zMin + (k + 0.5) * h);
			Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
			Eigen::Vector3d b = Eigen::Vector3d::Zero();
			for (int dk = -2; dk <= 2; dk++)
				for (int di = -2; di <= 2; di++) {
					const int kk = k + dk, ii = i + di;
					if (kk < 0 || kk >= nz || ii < 0 || ii >= nr)
						continue;
					for (uint32_t m : cells[kk * nr + ii].members) {
						if (!isFace[m])
							continue;
						const Eigen::Vector2d q
						    = Eigen::Vector2d(hp[m].r, hp[m].z) - centre;
						const double u = q.dot(t) / h, d = q.dot(e);
						const Eigen::Vector3d x(1.0, u, u * u);
						A += x * x.transpose();
						b += x * d;
					}
				}
			A.diagonal() += Eigen::Vector3d(1e-9, 1e-6, 1e-6) * std::max(A(0, 0), 1.0);
			const Eigen::Vector3d coef = A.ldlt().solve(b);
			for (uint32_t m : c.members) {
				const Eigen::Vector2d q
				    = Eigen::Vector2d(hp[m].r, hp[m].z) - centre;
				const double u = q.dot(t) / h, d = q.dot(e);
				offsetMm[m] = static_cast<float>(
				    d - (coef(0) + coef(1) * u + coef(2) * u * u));
			}
		}
}

/* Oriented normals: out of the material, so along the interior side on the interior face;
 * then the counts per face. */
void orientFaces(const Grid &grid, const std::vector<HalfPlanePoint> &hp,
    const std::vector<uint8_t> &isFace, bool normalsOriented, FaceResult &result)
{
	for (size_t i = 0; i < hp.size(); i++) {
		if (!isFace[i])
			continue;
		const Cell &c = grid.cells[grid.cellOf(hp[i])];
		const double s = hp[i].nr * c.wallNormal.x() + hp[i].nz * c.wallNormal.y();
		const bool interiorBySign = s > 0.0;
		const bool interiorBySide = result.offsetMm[i] > 0.0;
		bool interior = false;
		if (normalsOriented)
			interior = interiorBySign;
		else if (result.twoFaces)
			interior = interiorBySide;
		result.face[i] = static_cast<uint8_t>(interior ? Face::Interior : Face::Exterior);
	}
	for (uint8_t f : result.face) {
		if (f == static_cast<uint8_t>(Face::Exterior))
			result.exterior++;
		else if (f == static_cast<uint8_t>(Face::Interior))
			result.interior++;
		else
			result.breaks++;
	}
}

} // namespace

FaceResult classifyFaces(const std::vector<Eigen::Vector3f> &points,
    const std::vector<Eigen::Vector3f> &normals, const Eigen::Vector3d &axisOrigin,
    const Eigen::Vector3d &axisDirection, const FaceOptions &options)
{
	FaceResult result;
	const size_t n = points.size();
	if (normals.size() != n) {
		result.status
		    = {StatusCode::InvalidArgument, "classifyFaces needs one normal per point"};
		return result;
	}
	if (!(options.neighbourhoodMm > 0.0) || !(axisDirection.norm() > 0.0)) {
		result.status = {StatusCode::InvalidArgument,
		    "classifyFaces: the neighbourhood and the axis must be set"};
		return result;
	}
	const HalfPlane half = toHalfPlane(points, normals, axisOrigin, axisDirection);
	const std::vector<HalfPlanePoint> &hp = half.points;
	/* Cells of half the neighbourhood; each cell's wall is fitted over the 5 x 5 cells about
	 * it. */
	Grid grid;
	grid.rMin = half.rMin;
	grid.zMin = half.zMin;
	grid.h = 0.5 * options.neighbourhoodMm;
	grid.nr = std::max(1, static_cast<int>((half.rMax - half.rMin) / grid.h) + 1);
	grid.nz = std::max(1, static_cast<int>((half.zMax - half.zMin) / grid.h) + 1);
	if (static_cast<double>(grid.nr) * grid.nz > 4e6) {
		result.status = {StatusCode::InvalidArgument,
		    "classifyFaces: the neighbourhood is too small for the cloud's size"};
		return result;
	}
	grid.cells.resize(static_cast<size_t>(grid.nr) * grid.nz);
	binPoints(grid, hp);
	fitWallNormals(grid);
	result.face.assign(n, static_cast<uint8_t>(Face::Exterior));
	result.offsetMm.assign(n, 0.0f);
	const std::vector<uint8_t> isFace = markBreaks(grid, hp, options.faceCos, result.face);
	fitMiddle(grid, hp, isFace, result.offsetMm);
	/* Two faces: the face points lie well to either side of the middle, with few near it. */
	std::vector<double> absOffset;
	absOffset.reserve(n);
	for (size_t i = 0; i < n; i++)
		if (isFace[i])
			absOffset.push_back(std::abs(result.offsetMm[i]));
	const double medianHalf = absOffset.empty() ? 0.0 : median(absOffset);
	size_t nearMiddle = 0;
	for (double v : absOffset)
		nearMiddle += v < 0.3 * medianHalf;
	result.twoFaces
	    = medianHalf >= options.minHalfThicknessMm && nearMiddle < 0.1 * absOffset.size();
	orientFaces(grid, hp, isFace, options.normalsOriented, result);
	result.thicknessMm = result.twoFaces ? 2.0 * medianHalf : 0.0;
	return result;
}

} // namespace relicscan::unfold
