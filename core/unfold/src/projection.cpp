#include "projection.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include <opencv2/core/utility.hpp>

#include "relicscan/common/fast_math.h"

namespace relicscan::unfold {

namespace {

constexpr double kTwoPi = 2.0 * M_PI;

double wrapTwoPi(double a)
{
	a = std::fmod(a, kTwoPi);
	return a < 0 ? a + kTwoPi : a;
}

double wrapPi(double a)
{
	a = wrapTwoPi(a);
	return a > M_PI ? a - kTwoPi : a;
}

/* projectToPatch, inlined into the per-point loop.
 * The squared distance's third derivatives are 2 k.pu and 2 k.pv (the patch is linear in u and
 * in v), so after a full Newton step e the foot is within about |k| |e|^2 mm of the true one:
 * the loop stops there instead of taking one more step to see it is small. */
[[gnu::always_inline]] inline bool newtonFoot(const Patch &patch, const Eigen::Vector3d &q, double &u, double &v)
{
	const Eigen::Vector3d &puv = patch.duv();
	for (int it = 0; it < 8; it++) {
		const Eigen::Vector3d r = patch.at(u, v) - q;
		const Eigen::Vector3d pu = patch.du(v), pv = patch.dv(u);
		double h11 = pu.dot(pu), h22 = pv.dot(pv), h12 = pu.dot(pv) + r.dot(puv);
		const double g1 = pu.dot(r), g2 = pv.dot(r);
		double det = h11 * h22 - h12 * h12;
		bool newton = true;
		if (!(det > 1e-18 * h11 * h22)) {
			h12 = pu.dot(pv); // Gauss-Newton when the full Hessian is not positive
			det = h11 * h22 - h12 * h12;
			newton = false;
			if (!(det > 0))
				return false;
		}
		const double inv = -1.0 / det;
		const double du = (h22 * g1 - h12 * g2) * inv;
		const double dv = (h11 * g2 - h12 * g1) * inv;
		u += std::clamp(du, -1.0, 1.0);
		v += std::clamp(dv, -1.0, 1.0);
		const double step = std::abs(du) + std::abs(dv);
		if (step < 1e-6) // a micrometre on a 1 m cell
			return true;
		if (newton && step < 1.0 && patch.twist * step * step < kFootToleranceMm)
			return true; // converged quadratically: the next step would be below the tolerance
	}
	return false;
}

} // namespace

bool projectToPatch(const Patch &patch, const Eigen::Vector3d &q, double &u, double &v)
{
	return newtonFoot(patch, q, u, v);
}

std::vector<Patch> buildPatches(const std::vector<Eigen::Vector3d> &P, int rows, int cols)
{
	const int stride = cols + 1;
	std::vector<Patch> patches;
	patches.reserve(static_cast<size_t>(rows) * cols);
	for (int i = 0; i < rows; i++)
		for (int j = 0; j < cols; j++) {
			Patch &patch = patches.emplace_back(P[i * stride + j], P[i * stride + j + 1], P[(i + 1) * stride + j],
							    P[(i + 1) * stride + j + 1]);
			/* Outward is to the right of the profile seen with the columns running to the left
			 * (the rows run along the profile from its lowest point, the columns counter-
			 * clockwise seen from +Z): dv x du, with dv running from row i + 1 to row i. It
			 * holds on a base, a shoulder or a rim folding back, where a radial direction from
			 * the guide is zero or points inwards. */
			patch.outward = patch.dv(0.5).cross(patch.du(0.5));
		}
	return patches;
}

void ProfileLookup::build(const std::vector<Eigen::Vector3d> &p, const std::vector<double> &arcLength, double reachMm)
{
	const size_t n = p.size();
	r.resize(n);
	z.resize(n);
	arc = arcLength;
	double rMax = 0.0, zLo = 1e300, zHi = -1e300;
	for (size_t k = 0; k < n; k++) {
		r[k] = std::hypot(p[k].x(), p[k].y());
		z[k] = p[k].z();
		rMax = std::max(rMax, r[k]);
		zLo = std::min(zLo, z[k]);
		zHi = std::max(zHi, z[k]);
	}
	const double cell = std::max(0.2, (arc.back() + 1e-9) / 1000.0);
	inv = 1.0 / cell;
	r0 = -reachMm;
	z0 = zLo - reachMm;
	nr = static_cast<int>((rMax + 2 * reachMm) * inv) + 2;
	nz = static_cast<int>((zHi - zLo + 2 * reachMm) * inv) + 2;
	nearest.assign(static_cast<size_t>(nr) * nz, -1);
	std::vector<float> best(nearest.size(), 1e30f);
	const int reachCells = static_cast<int>(std::ceil(reachMm * inv));
	for (size_t k = 0; k < n; k++) {
		const int cr = static_cast<int>((r[k] - r0) * inv), cz = static_cast<int>((z[k] - z0) * inv);
		for (int a = std::max(0, cz - reachCells); a <= std::min(nz - 1, cz + reachCells); a++)
			for (int b = std::max(0, cr - reachCells); b <= std::min(nr - 1, cr + reachCells); b++) {
				const double dr = r0 + (b + 0.5) * cell - r[k], dz = z0 + (a + 0.5) * cell - z[k];
				const float d = static_cast<float>(dr * dr + dz * dz);
				const size_t at = static_cast<size_t>(a) * nr + b;
				if (d < best[at]) {
					best[at] = d;
					nearest[at] = static_cast<int32_t>(k);
				}
			}
	}
}

namespace {

/* Where a projection writes one point's figures (raw pointers: a store of a byte through them may
 * alias anything, and the vectors' data would be reloaded after each). */
struct ProjectionOut {
	float *x, *y, *d, *relief;
	int32_t *cell;
	uint8_t *beyondRows;
};

/* The tables of rows made once per projection: the sections' heights, each row's inverse height,
 * the meridian's angle per row in [0, 2 pi), the rows' shape about their mean. */
struct RowTables {
	std::vector<double> sectionZ, invRowHeight, meridianAngle0;
	std::vector<float> shapeTable;
};

RowTables rowTablesOf(const ProjectionGrid &grid, bool useProfile)
{
	const int rows = grid.rows;
	const Sections &sec = *grid.sections;
	RowTables t;
	t.sectionZ.resize(rows + 1);
	for (int i = 0; i <= rows; i++)
		t.sectionZ[i] = sec.origin[i].z();
	/* With the axis, s0 - s1 below is the row's height: its inverse per row. */
	t.invRowHeight.assign(rows, 0.0);
	for (int i = 0; i < rows; i++)
		if (t.sectionZ[i + 1] - t.sectionZ[i] != 0.0)
			t.invRowHeight[i] = 1.0 / (t.sectionZ[i + 1] - t.sectionZ[i]);
	/* With the straight axis and heights that rise along the rows, the profile is the robust
	 * spline r0(z) (prepareSmoothProfile) and the sections give only the shape around it (each
	 * row's fit less its mean, interpolated along the rows): decoration narrower than the
	 * spline's knots and bands all around are relief, not profile. */
	if (useProfile) {
		const std::span<const float> reliefTable = grid.reliefTable;
		std::vector<float> rowMean(rows + 1, 0.0f);
		for (int i = 0; i <= rows; i++) {
			double sum = 0.0;
			const float *tb = &reliefTable[static_cast<size_t>(i) * (kReliefAngles + 1)];
			for (int k = 0; k < kReliefAngles; k++)
				sum += tb[k];
			rowMean[i] = static_cast<float>(sum / kReliefAngles);
		}
		/* The rows' shape about their mean (the profile's radius is r0), tabulated around them. */
		t.shapeTable.resize(reliefTable.size());
		for (int i = 0; i <= rows; i++)
			for (int k = 0; k <= kReliefAngles; k++) {
				const size_t at = static_cast<size_t>(i) * (kReliefAngles + 1) + k;
				t.shapeTable[at] = reliefTable[at] - rowMean[i];
			}
	}
	t.meridianAngle0.resize(rows + 1);
	for (int i = 0; i <= rows; i++)
		t.meridianAngle0[i] = wrapTwoPi(sec.meridianAngle[i]);
	return t;
}

/* The projection of one point after another: views of the cloud, the grid and the row tables,
 * and the options, so that a copy of it on each core's stack is all locals (a store of a byte
 * otherwise reloads every captured array's pointer); then per point its row and column, its foot
 * on the patches, its development and its relief. */
struct PointProjector {
	std::span<const float> pointX, pointY, pointZ, pointR, pointTheta; // the cloud's
	int rows, cols, stride;
	std::span<const Eigen::Vector3d> origin, tangent, e1, e2;
	std::span<const double> meridianAngle;
	bool axisGuide, profileRows, thetaIsAngle, useProfile, reliefFromProfile;
	Method method;
	int seam;
	std::span<const Eigen::Vector2d> right, left;
	const PeerDevelopment *peers;
	const ProfileLookup *lookup;
	std::span<const double> rowArc, rowPos;
	std::span<const float> reliefTable, profileOff, profileInvNorm, shapeTable;
	std::span<const Patch> patches;
	std::span<const double> sectionZ, invRowHeight, meridianAngle0;
	double zStep, invZStep, colsPerRadian;
	float reliefToIndex;

	PointProjector(const CylindricalCloud &cloud, const ProjectionGrid &grid, const ProjectionOptions &options,
		       const RowTables &tables)
		: pointX(cloud.x), pointY(cloud.y), pointZ(cloud.z), pointR(cloud.r), pointTheta(cloud.theta), rows(grid.rows),
		  cols(grid.cols),
		  stride(grid.cols + 1), origin(grid.sections->origin), tangent(grid.sections->tangent),
		  e1(grid.sections->e1), e2(grid.sections->e2), meridianAngle(grid.sections->meridianAngle),
		  axisGuide(options.axisGuide), profileRows(options.profileRows), thetaIsAngle(options.thetaIsAngle),
		  useProfile(options.useProfile), reliefFromProfile(options.reliefFromProfile), method(options.method),
		  seam(grid.developed->seam),
		  right(grid.developed->right), left(grid.developed->left), peers(grid.peers), lookup(grid.lookup),
		  rowArc(grid.rowArc), rowPos(grid.rowPos), reliefTable(grid.reliefTable), profileOff(grid.profileOff),
		  profileInvNorm(grid.profileInvNorm), shapeTable(tables.shapeTable), patches(grid.patches),
		  sectionZ(tables.sectionZ), invRowHeight(tables.invRowHeight), meridianAngle0(tables.meridianAngle0)
	{
		/* With the axis the sections are planes z = z_i, increasing: a guess from the mean
		 * spacing, corrected by stepping (the split by meridian spaces them unevenly). */
		zStep = (sectionZ[rows] - sectionZ[0]) / rows;
		invZStep = zStep > 0 ? 1.0 / zStep : 0.0;
		colsPerRadian = cols / kTwoPi;
		reliefToIndex = static_cast<float>(kReliefAngles / kTwoPi);
	}

	const Patch &patchOf(int i, int j) const { return patches[static_cast<size_t>(i) * cols + j]; }

	int rowOf(const Eigen::Vector3d &p) const
	{
		if (axisGuide) {
			const double z = p.z();
			int i = zStep > 0 ? static_cast<int>(std::clamp((z - sectionZ[0]) * invZStep, 0.0, double(rows - 1)))
					  : 0;
			while (i > 0 && z < sectionZ[i])
				i--;
			while (i < rows - 1 && z >= sectionZ[i + 1])
				i++;
			return i;
		}
		int lo = 0, hi = rows; // largest i with (p - O_i).t_i >= 0
		if ((p - origin[0]).dot(tangent[0]) < 0)
			return 0;
		while (hi - lo > 1) {
			const int mid = (lo + hi) / 2;
			if ((p - origin[mid]).dot(tangent[mid]) >= 0)
				lo = mid;
			else
				hi = mid;
		}
		return std::min(lo, rows - 1);
	}

	/* The relief of a point (see UnfoldResult::relief): its signed distance in the section's
	 * half-plane from the smooth profile at its angle, t its position between rows i and i + 1
	 * (beyond the first and last rows the profile goes straight on), rel its angle from the
	 * meridian, rho its distance from the guide, zq its position along the guide. With the
	 * robust profile: the point's distance from r0 less the rows' shape. */
	float shapeRelief(int i, double t, double rel, size_t idx) const
	{
		const float f = static_cast<float>(rel) * reliefToIndex;
		const int k = std::clamp(static_cast<int>(f), 0, kReliefAngles - 1);
		const float w = f - k;
		auto shapeAt = [&](int row) {
			const float *tb = &shapeTable[static_cast<size_t>(row) * (kReliefAngles + 1) + k];
			return tb[0] + w * (tb[1] - tb[0]);
		};
		const float d1 = shapeAt(i), d2 = shapeAt(i + 1);
		const float d0 = i > 0 ? shapeAt(i - 1) : d1, d3 = i + 2 <= rows ? shapeAt(i + 2) : d2;
		const float tc = static_cast<float>(std::clamp(t, 0.0, 1.0));
		const float a = -d0 + d2, b = 2 * d0 - 5 * d1 + 4 * d2 - d3, c = -d0 + 3 * d1 - 3 * d2 + d3;
		const float shape = 0.5f * (2 * d1 + tc * (a + tc * (b + tc * c)));
		return (profileOff[idx] - shape) * profileInvNorm[idx];
	}

	/* The robust profile's alone: the point's distance from r0 along the profile's normal. */
	float profileRelief(size_t idx) const { return profileOff[idx] * profileInvNorm[idx]; }

	float smoothRelief(int i, double t, double rel, double rho, double zq) const
	{
		const float f = static_cast<float>(rel) * reliefToIndex;
		const int k = std::clamp(static_cast<int>(f), 0, kReliefAngles - 1);
		const float w = f - k;
		auto radiusAt = [&](int row) {
			const float *tb = &reliefTable[static_cast<size_t>(row) * (kReliefAngles + 1) + k];
			return static_cast<double>(tb[0] + w * (tb[1] - tb[0]));
		};
		const double r1 = radiusAt(i), r2 = radiusAt(i + 1), z1 = rowPos[i], z2 = rowPos[i + 1];
		const double r0 = i > 0 ? radiusAt(i - 1) : 2 * r1 - r2, z0 = i > 0 ? rowPos[i - 1] : 2 * z1 - z2;
		const double r3 = i + 2 <= rows ? radiusAt(i + 2) : 2 * r2 - r1;
		const double z3 = i + 2 <= rows ? rowPos[i + 2] : 2 * z2 - z1;
		const double tc = std::clamp(t, 0.0, 1.0), ext = t - tc;
		/* Catmull-Rom: value and derivative at tc. */
		auto spline = [tc](double p0, double p1, double p2, double p3, double &d) {
			const double a = -p0 + p2, b = 2 * p0 - 5 * p1 + 4 * p2 - p3, c = -p0 + 3 * p1 - 3 * p2 + p3;
			d = 0.5 * (a + tc * (2 * b + 3 * c * tc));
			return 0.5 * (2 * p1 + tc * (a + tc * (b + tc * c)));
		};
		double dr, dz;
		const double r = spline(r0, r1, r2, r3, dr) + dr * ext;
		const double z = spline(z0, z1, z2, z3, dz) + dz * ext;
		const double len = std::sqrt(dr * dr + dz * dz);
		if (!(len > 1e-12))
			return static_cast<float>(rho - r);
		return static_cast<float>(((rho - r) * dz - (zq - z) * dr) / len);
	}

	/* Where a point starts: its row i and height fraction frac in it (by the profile's arc, the
	 * height or the sections' planes), its offset rq from the section's origin and height s0
	 * along its tangent, its angle rel from the meridian, and the column j and the seed (u, v). */
	struct Start {
		int i, j;
		double frac, s0, ang, rel, u, v;
		Eigen::Vector3d rq;
	};

	[[gnu::always_inline]] Start locate(int idx, const Eigen::Vector3d &q) const
	{
		Start st;
		int &i = st.i;
		double &frac = st.frac;
		double along = 0.0;
		if (profileRows && lookup->arcOf(pointR[idx], q.z(), along)) {
			i = static_cast<int>(std::upper_bound(rowArc.begin(), rowArc.end(), along) - rowArc.begin()) - 1;
			i = std::clamp(i, 0, rows - 1);
			const double span = rowArc[i + 1] - rowArc[i];
			frac = span > 0 ? (along - rowArc[i]) / span : 0.5;
		} else {
			i = rowOf(q);
			frac = 0.5;
		}
		st.rq = q - origin[i];
		st.s0 = st.rq.dot(tangent[i]);
		if (profileRows) {
			/* frac from the profile (above) */
		} else if (axisGuide) {
			frac = invRowHeight[i] != 0.0 ? st.s0 * invRowHeight[i] : 0.5;
		} else {
			const double s1 = (q - origin[i + 1]).dot(tangent[i + 1]);
			frac = (st.s0 - s1) != 0.0 ? st.s0 / (st.s0 - s1) : 0.5;
		}
		/* The paper's method needs the angle only to pick the column and seed u (Newton
		 * refines u): the fast atan2 does; the analytic peers use the angle itself. */
		if (thetaIsAngle)
			st.ang = pointTheta[idx]; // the sections' frame is the aligned one: cached per point
		else {
			const double ay = st.rq.dot(e2[i]), ax = st.rq.dot(e1[i]);
			st.ang = method == Method::Paper ? fastAtan2(ay, ax) : std::atan2(ay, ax);
		}
		st.rel = st.ang - meridianAngle0[i]; // in (-3 pi, pi]
		while (st.rel < 0.0)
			st.rel += kTwoPi;
		const double colPos = st.rel * colsPerRadian;
		st.j = std::clamp(static_cast<int>(colPos), 0, cols - 1);
		st.u = colPos - st.j;
		st.v = 1.0 - frac;
		return st;
	}

	/* A peer's development (a cylinder or a cone): by the angle, not the patches. */
	[[gnu::always_inline]] void developPeer(int idx, const Eigen::Vector3d &q, const Start &st, ProjectionOut out) const
	{
		const int i = st.i;
		const double phi = wrapPi(st.ang - meridianAngle[i]);
		float dd = 0.0f;
		const Eigen::Vector2d xy = peers->develop(q, phi, dd);
		out.x[idx] = static_cast<float>(xy.x());
		out.y[idx] = static_cast<float>(xy.y());
		out.d[idx] = dd;
		out.cell[idx] = i * cols + st.j;
		const Eigen::Vector3d radial = st.rq - st.s0 * tangent[i];
		out.relief[idx] = reliefFromProfile ? profileRelief(idx)
						    : smoothRelief(i, st.frac, st.rel, radial.norm(), rowPos[i] + st.s0);
		out.beyondRows[idx] = (i == 0 && st.frac < 0.0) || (i == rows - 1 && st.frac > 1.0);
	}

	/* Newton on the patch (i, j) from (u, v), moving to the neighbouring patch while the foot
	 * leaves it (at most four moves); true when the foot is a stationary point of the patch it
	 * ends on. */
	[[gnu::always_inline]] bool walkPatches(const Eigen::Vector3d &q, int &i, int &j, double &u, double &v) const
	{
		bool converged = false;
		for (int moves = 0; moves < 4; moves++) {
			converged = newtonFoot(patchOf(i, j), q, u, v);
			int di = 0, dj = 0;
			if (u < -1e-6)
				dj = -1;
			else if (u > 1 + 1e-6)
				dj = 1;
			if (v > 1 + 1e-6 && i > 0)
				di = -1;
			else if (v < -1e-6 && i < rows - 1)
				di = 1;
			if (di == 0 && dj == 0)
				break;
			converged = false; // moved on (a crease between patches can end the loop here)
			if (dj != 0) {
				j = (j + dj + cols) % cols;
				u = dj < 0 ? std::min(1.0, u + 1.0) : std::max(0.0, u - 1.0);
			}
			if (di != 0) {
				i += di;
				v = di < 0 ? std::max(0.0, v - 1.0) : std::min(1.0, v + 1.0);
			}
		}
		return converged;
	}

	/* The paper's method: the foot on the patches, D, the development by (u, v) and the relief. */
	[[gnu::always_inline]] void projectOnPatches(int idx, const Eigen::Vector3d &q, Start st, ProjectionOut out) const
	{
		int i = st.i, j = st.j;
		double u = st.u, v = st.v;
		const bool converged = walkPatches(q, i, j, u, v);
		const Patch *patch = &patchOf(i, j);
		/* Rows beyond the first and last extrapolate: v > 1 lies below row 0 (the first
		 * cell, i = 0), v < 0 above the last row (i = rows - 1). */
		const double uc = std::clamp(u, 0.0, 1.0);
		const double vc = std::clamp(std::clamp(v, i == rows - 1 ? -1e9 : 0.0, i == 0 ? 1e9 : 1.0), -3.0, 4.0);
		const bool inside = converged && uc == u && vc == v;
		out.beyondRows[idx] = (i == 0 && vc > 1.0) || (i == rows - 1 && vc < 0.0);
		u = uc;
		v = vc;
		const Eigen::Vector3d foot = patch->at(u, v);
		double dist;
		if (inside) {
			/* The foot is the closest point: q - foot lies along the normal there, so D is
			 * its length, signed by the side of the patch q is on. */
			const Eigen::Vector3d off = q - foot;
			/* The sign as a factor, not a branch: on relief and noise it is a coin toss,
			 * and a mispredicted branch waited for the square root (the same value). */
			const double side = off.dot(patch->outward) < 0 ? -1.0 : 1.0;
			dist = side * off.norm();
		} else {
			const Eigen::Vector3d normal = patch->dv(u).cross(patch->du(v)); // outward (see above)
			const double nn = normal.norm();
			dist = nn > 0 ? (q - foot).dot(normal) / nn : (q - foot).norm();
		}
		const std::span<const Eigen::Vector2d> dev = j < seam ? right : left;
		const Eigen::Vector2d &A = dev[i * stride + j], &B = dev[i * stride + j + 1],
				      &C = dev[(i + 1) * stride + j], &E = dev[(i + 1) * stride + j + 1];
		const Eigen::Vector2d xy = (1 - u) * (1 - v) * C + u * (1 - v) * E + (1 - u) * v * A + u * v * B;
		out.x[idx] = static_cast<float>(xy.x());
		out.y[idx] = static_cast<float>(xy.y());
		out.d[idx] = static_cast<float>(dist);
		out.cell[idx] = i * cols + j;
		if (reliefFromProfile) {
			out.relief[idx] = profileRelief(idx);
		} else if (useProfile) {
			out.relief[idx] = shapeRelief(i, 1.0 - v, st.rel, idx);
		} else if (thetaIsAngle) {
			out.relief[idx] = smoothRelief(i, 1.0 - v, st.rel, pointR[idx], q.z() - sectionZ[0]);
		} else {
			const Eigen::Vector3d rqi = q - origin[i];
			const double si = rqi.dot(tangent[i]);
			out.relief[idx] = smoothRelief(i, 1.0 - v, st.rel, (rqi - si * tangent[i]).norm(), rowPos[i] + si);
		}
	}

	[[gnu::always_inline]] void project(int idx, ProjectionOut out) const
	{
		const Eigen::Vector3d q(pointX[idx], pointY[idx], pointZ[idx]);
		const Start st = locate(idx, q);
		if (method != Method::Paper)
			developPeer(idx, q, st, out);
		else
			projectOnPatches(idx, q, st, out);
	}
};

} // namespace

ProjectionResult projectPoints(const CylindricalCloud &cloud, const ProjectionGrid &grid,
			       const ProjectionOptions &options, std::vector<uint8_t> reuse)
{
	ProjectionResult result;
	const size_t n = cloud.size();
	result.x.assign(n, 0.0f);
	result.y.assign(n, 0.0f);
	result.d.assign(n, 0.0f);
	result.cell.assign(n, 0);
	result.relief.assign(n, 0.0f);
	result.beyondRows = std::move(reuse);
	result.beyondRows.resize(n); // every entry is written by the projection
	const RowTables tables = rowTablesOf(grid, options.useProfile);
	const PointProjector projector(cloud, grid, options, tables);
	const ProjectionOut out{result.x.data(),      result.y.data(),    result.d.data(),
				result.relief.data(), result.cell.data(), result.beyondRows.data()};
	cv::parallel_for_(cv::Range(0, static_cast<int>(n)), [projector, out](const cv::Range &range) {
		const PointProjector p = projector; // locals (see PointProjector)
		const ProjectionOut o = out;
		for (int idx = range.start; idx < range.end; idx++)
			p.project(idx, o);
	});
	return result;
}

} // namespace relicscan::unfold
