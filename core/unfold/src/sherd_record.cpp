#include "relicscan/unfold/sherd_record.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>

#include <Eigen/Dense>

#include "relicscan/unfold/sherd_faces.h"

namespace relicscan::unfold
{

namespace
{

constexpr double kDeg = M_PI / 180.0;
constexpr double kWholeArcDeg = 330.0;

double medianOf(std::vector<double> v)
{
	if (v.empty())
		return 0.0;
	const size_t k = v.size() / 2;
	std::nth_element(v.begin(), v.begin() + k, v.end());
	return v[k];
}

double percentileOf(std::vector<double> v, double q)
{
	if (v.empty())
		return 0.0;
	const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
	std::nth_element(v.begin(), v.begin() + k, v.end());
	return v[k];
}

/* A point in the profile's half-plane. */
struct HalfPoint {
	Eigen::Vector2d q; // (r, z)
	double theta; // about the axis, radians in (-pi, pi]
	uint32_t index; // in the cloud
};

/* Whether a point of that part is drawn: the wall and the base, and a fragment's interior and
 * break faces (parts 4 and 5); not an appendage (2) nor an end inside the wall (3). */
inline bool drawnPart(uint8_t p)
{
	return p < 2 || p >= 4;
}

std::vector<HalfPoint> toHalfPlane(const std::vector<Eigen::Vector3f> &points,
    const AxisResult &axis, const std::vector<uint8_t> *part, size_t maxPoints)
{
	const Eigen::Matrix3d R = alignedFrame(axis.direction.normalized());
	size_t usable = points.size();
	if (part && part->size() == points.size())
		usable = std::count_if(part->begin(), part->end(), drawnPart);
	const size_t stride
	    = std::max<size_t>(1, (usable + maxPoints - 1) / std::max<size_t>(maxPoints, 1));
	/* Every stride-th drawn point, the first included: picked first in a loop of its own (with
	 * the transform in it, the pick cost 27 instructions a point of the whole cloud). */
	std::vector<uint32_t> picked;
	picked.reserve(usable / stride + 1);
	if (part && part->size() == points.size()) {
		/* In blocks of 64: a block of drawn points only (a whole vessel's wall, nearly all of
		 * them) has its picks every stride from the first, counted, not tested point by point
		 * (17 instructions a point of the cloud); a block with other parts is walked. */
		const uint8_t *const pp = part->data();
		const size_t n = points.size();
		constexpr size_t kBlock = 64;
		size_t skip = 0; // drawn points to pass before the next pick
		auto walk = [&](size_t from, size_t to) {
			for (size_t i = from; i < to; i++) {
				if (!drawnPart(pp[i]))
					continue;
				if (skip == 0) {
					picked.push_back(static_cast<uint32_t>(i));
					skip = stride;
				}
				skip--;
			}
		};
		size_t i = 0;
		for (; i + kBlock <= n; i += kBlock) {
			unsigned drawn = 0;
			for (size_t j = 0; j < kBlock; j++)
				drawn += drawnPart(pp[i + j]);
			if (drawn != kBlock) {
				walk(i, i + kBlock);
				continue;
			}
			size_t j = skip;
			for (; j < kBlock; j += stride)
				picked.push_back(static_cast<uint32_t>(i + j));
			skip = j - kBlock;
		}
		walk(i, n);
	} else {
		for (size_t i = 0; i < points.size(); i += stride)
			picked.push_back(static_cast<uint32_t>(i));
	}
	std::vector<HalfPoint> out(picked.size());
	for (size_t k = 0; k < picked.size(); k++) {
		const uint32_t i = picked[k];
		const Eigen::Vector3d a = R * (points[i].cast<double>() - axis.origin);
		out[k] = {{std::hypot(a.x(), a.y()), a.z()}, std::atan2(a.y(), a.x()), i};
	}
	return out;
}

/* The arc the angles cover: 360 degrees less the largest gap between them. The gap without
 * sorting: in 2n buckets over the angles' range, narrower than half the mean gap, no two angles
 * of one bucket are as far apart as the largest gap, which is thus between a bucket's largest
 * angle and the next filled bucket's smallest (the same two angles and difference as sorted). */
double coveredArcDeg(std::vector<double> theta)
{
	if (theta.size() < 2)
		return 0.0;
	const auto [lo, hi] = std::minmax_element(theta.begin(), theta.end());
	const double front = *lo, back = *hi;
	double gap = front + 2.0 * M_PI - back;
	if (back > front) {
		const size_t nb = 2 * theta.size();
		const double scale = static_cast<double>(nb) / (back - front);
		std::vector<std::pair<double, double>> bucket(nb, {1e300, -1e300}); // smallest, largest
		for (const double t : theta) {
			auto &b = bucket[std::min(nb - 1, static_cast<size_t>((t - front) * scale))];
			b.first = std::min(b.first, t);
			b.second = std::max(b.second, t);
		}
		double last = front;
		for (const auto &b : bucket)
			if (b.second >= b.first) {
				gap = std::max(gap, b.first - last);
				last = b.second;
			}
	}
	return std::clamp(360.0 - gap / kDeg, 0.0, 360.0);
}

/* Points of the half-plane in cells, for the disc queries of the walk. */
struct Grid {
	double cell = 1.0;
	Eigen::Vector2d lo = Eigen::Vector2d::Zero();
	int nx = 1, ny = 1;
	std::vector<std::vector<uint32_t>> cells;

	Grid(const std::vector<Eigen::Vector2d> &q, double cellMm)
	{
		Eigen::Vector2d hi = Eigen::Vector2d::Constant(-1e300);
		lo = Eigen::Vector2d::Constant(1e300);
		for (const auto &p : q) {
			lo = lo.cwiseMin(p);
			hi = hi.cwiseMax(p);
		}
		cell = cellMm;
		/* At most about a million cells. */
		while ((hi.x() - lo.x()) / cell * (hi.y() - lo.y()) / cell > 1e6)
			cell *= 2.0;
		nx = static_cast<int>((hi.x() - lo.x()) / cell) + 1;
		ny = static_cast<int>((hi.y() - lo.y()) / cell) + 1;
		cells.resize(static_cast<size_t>(nx) * ny);
		for (size_t i = 0; i < q.size(); i++)
			cells[cellIndex(q[i])].push_back(static_cast<uint32_t>(i));
	}
	size_t cellIndex(const Eigen::Vector2d &p) const
	{
		const int x = std::clamp(static_cast<int>((p.x() - lo.x()) / cell), 0, nx - 1);
		const int y = std::clamp(static_cast<int>((p.y() - lo.y()) / cell), 0, ny - 1);
		return static_cast<size_t>(y) * nx + x;
	}
	template<typename Fn>
	void forDisc(const std::vector<Eigen::Vector2d> &q, const Eigen::Vector2d &c, double radius,
	    const Fn &fn) const
	{
		const int x0 = static_cast<int>(std::floor((c.x() - radius - lo.x()) / cell)),
			  x1 = static_cast<int>(std::floor((c.x() + radius - lo.x()) / cell)),
			  y0 = static_cast<int>(std::floor((c.y() - radius - lo.y()) / cell)),
			  y1 = static_cast<int>(std::floor((c.y() + radius - lo.y()) / cell));
		const double r2 = radius * radius;
		for (int y = std::max(0, y0); y <= std::min(ny - 1, y1); y++)
			for (int x = std::max(0, x0); x <= std::min(nx - 1, x1); x++)
				for (uint32_t i : cells[static_cast<size_t>(y) * nx + x])
					if ((q[i] - c).squaredNorm() <= r2)
						fn(i);
	}
};

struct Disc {
	size_t count = 0;
	Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
	Eigen::Vector2d direction = Eigen::Vector2d::UnitX(); // principal
};

Disc disc(const Grid &grid, const std::vector<Eigen::Vector2d> &q, const Eigen::Vector2d &c,
    double radius)
{
	Disc d;
	Eigen::Vector2d sum = Eigen::Vector2d::Zero();
	Eigen::Matrix2d sq = Eigen::Matrix2d::Zero();
	grid.forDisc(q, c, radius, [&](uint32_t i) {
		const Eigen::Vector2d p = q[i] - c;
		sum += p;
		sq += p * p.transpose();
		d.count++;
	});
	if (d.count == 0)
		return d;
	const Eigen::Vector2d mean = sum / double(d.count);
	d.centroid = c + mean;
	const Eigen::Matrix2d cov = sq / double(d.count) - mean * mean.transpose();
	Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
	d.direction = eig.eigenvectors().col(1).normalized();
	return d;
}

/* The wall's middle line, a polyline with its end segments extended. */
/* The wall's middle line: its vertices and the arc length at each, fixed when it is made (so
 * are the segments' boxes that project reads). */
class MidLine
{
public:
	MidLine() = default;
	MidLine(std::vector<Eigen::Vector2d> vertices, std::vector<double> arcs)
	    : vertices_(std::move(vertices))
	    , arcs_(std::move(arcs))
	{
		if (vertices_.size() >= 2)
			boxSegments();
	}
	const std::vector<Eigen::Vector2d> &vertices() const { return vertices_; }
	const std::vector<double> &arcs() const { return arcs_; }
	/* The same line from its other end (the arcs measured from there). */
	MidLine reversed() const
	{
		std::vector<Eigen::Vector2d> rm(vertices_.rbegin(), vertices_.rend());
		std::vector<double> rs(arcs_.rbegin(), arcs_.rend());
		const double total = arcs_.empty() ? 0.0 : arcs_.back();
		for (double &a : rs)
			a = total - a;
		return {std::move(rm), std::move(rs)};
	}

	bool ok() const { return vertices_.size() >= 2; }
	/* The arc s and the signed offset d (to the left of the direction of travel) of q: on the
	 * nearest segment (the first of equals). A segment whose bounding box is farther than the
	 * nearest found so far is not measured (the same segment, the same figures, as measuring
	 * all of them in turn). */
	void project(const Eigen::Vector2d &q, double &sOut, double &dOut) const
	{
		const size_t K = vertices_.size() - 1;
		double best = 1e300;
		size_t bestI = K;
		auto measure = [&](size_t i) {
			const Eigen::Vector2d e = vertices_[i + 1] - vertices_[i];
			const double len = arcs_[i + 1] - arcs_[i];
			const Eigen::Vector2d u = e / len;
			double lambda = (q - vertices_[i]).dot(u);
			if (i > 0)
				lambda = std::max(lambda, 0.0);
			if (i + 1 < K)
				lambda = std::min(lambda, len);
			const Eigen::Vector2d foot = vertices_[i] + lambda * u, off = q - foot;
			const double dist = off.squaredNorm();
			if (dist < best || (dist == best && i < bestI)) {
				best = dist;
				bestI = i;
				sOut = arcs_[i] + lambda;
				dOut = u.x() * off.y() - u.y() * off.x();
			}
		};
		/* The end segments reach on without bound: always measured; then the last query's
		 * nearest (neighbouring points, a near bound). */
		measure(0);
		if (K > 1)
			measure(K - 1);
		if (hint_ > 0 && hint_ + 1 < K)
			measure(hint_);
		/* The margin covers the rounding of a measured distance. */
		auto farther = [&](const Eigen::Vector2d &lo, const Eigen::Vector2d &hi) {
			const double dx = std::max(std::max(lo.x() - q.x(), q.x() - hi.x()), 0.0),
				     dy = std::max(std::max(lo.y() - q.y(), q.y() - hi.y()), 0.0);
			return dx * dx + dy * dy > best * (1.0 + 1e-9) + 1e-18;
		};
		/* The inner segments in runs of kRun, each run in its box first. */
		for (size_t b = 0; b < runLo_.size(); b++) {
			if (farther(runLo_[b], runHi_[b]))
				continue;
			const size_t end = std::min(K - 1, 1 + (b + 1) * kRun);
			for (size_t i = 1 + b * kRun; i < end; i++)
				if (i != hint_ && !farther(boxLo_[i], boxHi_[i]))
					measure(i);
		}
		hint_ = bestI;
	}
	/* project of n points (pointOf(i) the i-th), in the order of their height: each the last
	 * one's neighbour, whose nearest segment is measured first (the same figures as in any
	 * order, and the farther segments' boxes are passed over). */
	template<typename PointOf>
	void projectAll(size_t n, const PointOf &pointOf, double *sOut, double *dOut) const
	{
		std::vector<std::pair<double, uint32_t>> order(n);
		for (size_t i = 0; i < n; i++)
			order[i] = {pointOf(i).y(), static_cast<uint32_t>(i)};
		std::sort(order.begin(), order.end());
		for (const auto &[z, i] : order)
			project(pointOf(i), sOut[i], dOut[i]);
	}
private:
	void boxSegments()
	{
		const size_t K = vertices_.size() - 1;
		boxLo_.resize(K);
		boxHi_.resize(K);
		for (size_t i = 0; i < K; i++) {
			/* A foot at lambda = len is vertices_[i + 1] to within rounding: the box is grown by
			 * a micrometre's millionth. */
			boxLo_[i] = vertices_[i].cwiseMin(vertices_[i + 1]).array() - 1e-9;
			boxHi_[i] = vertices_[i].cwiseMax(vertices_[i + 1]).array() + 1e-9;
		}
		runLo_.clear();
		runHi_.clear();
		for (size_t i = 1; i + 1 < K; i += kRun) {
			Eigen::Vector2d lo = boxLo_[i], hi = boxHi_[i];
			for (size_t k = i + 1; k < std::min(K - 1, i + kRun); k++) {
				lo = lo.cwiseMin(boxLo_[k]);
				hi = hi.cwiseMax(boxHi_[k]);
			}
			runLo_.push_back(lo);
			runHi_.push_back(hi);
		}
		hint_ = 0;
	}
	static constexpr size_t kRun = 16;
	std::vector<Eigen::Vector2d> vertices_;
	std::vector<double> arcs_; // arc length at each vertex
	std::vector<Eigen::Vector2d> boxLo_, boxHi_, runLo_, runHi_;
	/* The last query's nearest segment: the next query (a neighbouring point) measures it
	 * first. Only a hint: any value gives the same figures. */
	mutable size_t hint_ = 0;
};

MidLine walkMidLine(const std::vector<Eigen::Vector2d> &q, double radius)
{
	MidLine line;
	if (q.size() < 20)
		return line;
	const Grid grid(q, radius);
	Eigen::Vector2d centre = Eigen::Vector2d::Zero();
	for (const auto &p : q)
		centre += p;
	centre /= double(q.size());
	/* From the point nearest the section's centroid (on the wall, in its middle part, where a
	 * disc's principal direction is along the wall), both ways. */
	size_t near = 0;
	double nearDist = 1e300, farDist = 0.0;
	for (size_t i = 0; i < q.size(); i++) {
		const double d2 = (q[i] - centre).squaredNorm();
		farDist = std::max(farDist, d2);
		if (d2 < nearDist) {
			nearDist = d2;
			near = i;
		}
	}
	const size_t minCount = 8;
	const Disc d0 = disc(grid, q, q[near], radius);
	if (d0.count < minCount)
		return line;
	const double step = 0.5 * radius;
	const int maxSteps = static_cast<int>(4.0 * (std::sqrt(farDist) + radius) / step) + 10;
	auto walk = [&](Eigen::Vector2d c, Eigen::Vector2d t) {
		std::vector<Eigen::Vector2d> out;
		for (int k = 0; k < maxSteps; k++) {
			const Eigen::Vector2d next = c + step * t;
			const Disc d = disc(grid, q, next, radius);
			if (d.count < minCount)
				break;
			Eigen::Vector2d t2 = d.direction;
			if (t2.dot(t) < 0.0)
				t2 = -t2;
			/* Past the end: the disc's centroid stops advancing (its points lie behind
			 * it), or the way turns back. The step goes no farther than the centroid.
			 */
			const double progress = (d.centroid - c).dot(t);
			if (progress < 0.25 * step || t2.dot(t) < std::cos(60.0 * kDeg))
				break;
			const Eigen::Vector2d base = c + std::min(step, progress) * t,
					      h = d.centroid - base;
			const Eigen::Vector2d moved = base + (h - h.dot(t2) * t2);
			out.push_back(moved);
			c = moved;
			t = t2;
		}
		return out;
	};
	const std::vector<Eigen::Vector2d> ahead = walk(d0.centroid, d0.direction),
					   behind = walk(d0.centroid, -d0.direction);
	std::vector<Eigen::Vector2d> m(behind.rbegin(), behind.rend());
	m.push_back(d0.centroid);
	m.insert(m.end(), ahead.begin(), ahead.end());
	std::vector<double> s(1, 0.0);
	for (size_t i = 1; i < m.size(); i++)
		s.push_back(s.back() + (m[i] - m[i - 1]).norm());
	return {std::move(m), std::move(s)};
}

/* From the lower end to the upper end. */
void orderUp(MidLine &line)
{
	if (line.ok() && line.vertices().front().y() > line.vertices().back().y())
		line = line.reversed();
}

/* The middle line of a section, walked twice: first with a wide disc, then with one reaching
 * well across the wall (1.3 x its thickness: the faces' points lie on two lines, and the disc
 * must hold more of them along the wall than across it for its principal direction to follow it;
 * measured as the spread of the offsets across the first line), ordered from its lower end to its
 * upper end. */
MidLine sectionLine(const std::vector<Eigen::Vector2d> &q, double &thicknessOut, double &radiusOut)
{
	/* The first disc reaches across any wall (a quarter of the section's extent, 3 to 25 mm):
	 * a smaller one may walk around a thick wall's outline instead of along its middle. */
	Eigen::Vector2d lo = Eigen::Vector2d::Constant(1e300),
			hi = Eigen::Vector2d::Constant(-1e300);
	for (const auto &p : q) {
		lo = lo.cwiseMin(p);
		hi = hi.cwiseMax(p);
	}
	double radius = std::clamp(0.25 * (hi - lo).norm(), 3.0, 25.0);
	/* A short, thick section (a disc reaching across its wall covers most of it) is one
	 * straight segment along its principal direction, through its centroid. */
	auto straight = [&]() {
		Eigen::Vector2d mean = Eigen::Vector2d::Zero();
		for (const auto &p : q)
			mean += p;
		mean /= double(q.size());
		Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
		for (const auto &p : q)
			cov += (p - mean) * (p - mean).transpose();
		Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(cov);
		const Eigen::Vector2d t = eig.eigenvectors().col(1).normalized();
		const double half = 0.5 * (hi - lo).norm();
		return MidLine({mean - half * t, mean + half * t}, {0.0, 2.0 * half});
	};
	MidLine line;
	for (int pass = 0; pass < 2; pass++) {
		line = walkMidLine(q, radius);
		if (line.vertices().size() < 3)
			line = straight();
		/* The wall's width: per 2 mm of arc, the 2nd to 98th percentile of the offsets. */
		const double bin = 2.0;
		const int nb
		    = std::max(1, static_cast<int>((line.arcs().back() + 4.0 * radius) / bin) + 1);
		std::vector<std::vector<double>> offsets(nb);
		std::vector<double> qs(q.size()), qd(q.size());
		line.projectAll(
		    q.size(), [&](size_t i) -> const Eigen::Vector2d & { return q[i]; }, qs.data(), qd.data());
		for (size_t i = 0; i < q.size(); i++) {
			const int b = static_cast<int>((qs[i] + 2.0 * radius) / bin);
			if (b >= 0 && b < nb)
				offsets[b].push_back(qd[i]);
		}
		std::vector<double> widths;
		for (auto &o : offsets)
			if (o.size() >= 20)
				widths.push_back(percentileOf(o, 0.98) - percentileOf(o, 0.02));
		thicknessOut = medianOf(widths);
		const double wanted = std::max(2.0, 1.3 * thicknessOut);
		if (pass == 0 && std::abs(wanted - radius) < 0.2 * radius)
			break;
		radius = wanted;
	}
	radiusOut = radius;
	orderUp(line);
	return line;
}

/* Whether the section's end (upper: the largest arc, else the smallest) is a rim: the topmost
 * (bottommost) point of the section, with an edge that is a horizontal circle. */
struct EndTest {
	bool rim = false;
	double arcDeg = 0.0;
	double edgeS = 0.0; // the edge's arc
};

EndTest testEnd(const std::vector<HalfPoint> &pts, const std::vector<double> &s, bool upper,
    double arcDeg, double radius, const RecordOptions &o)
{
	EndTest out;
	constexpr int kBins = 180;
	const double sign = upper ? 1.0 : -1.0;
	/* Per bin of angle, the farthest the points reach along the profile towards that end (the
	 * second farthest, against a stray point). */
	std::vector<double> first(kBins, -1e300), second(kBins, -1e300);
	std::vector<int> count(kBins, 0);
	auto binOf = [](double theta) {
		return std::clamp(
		    static_cast<int>((theta + M_PI) / (2.0 * M_PI) * kBins), 0, kBins - 1);
	};
	for (size_t i = 0; i < pts.size(); i++) {
		const int b = binOf(pts[i].theta);
		const double v = sign * s[i];
		count[b]++;
		if (v > first[b]) {
			second[b] = first[b];
			first[b] = v;
		} else if (v > second[b])
			second[b] = v;
	}
	std::vector<double> reach, gaps, lowest(kBins, 1e300);
	for (size_t i = 0; i < pts.size(); i++) {
		const int b = binOf(pts[i].theta);
		lowest[b] = std::min(lowest[b], sign * s[i]);
	}
	for (int b = 0; b < kBins; b++)
		if (count[b] >= 5) {
			reach.push_back(second[b]);
			gaps.push_back((first[b] - lowest[b]) / count[b]);
		}
	if (reach.size() < 2)
		return out;
	/* The second farthest point of a bin lies about two gaps between points short of its edge:
	 * the tolerance grows by that in a sparse cloud. */
	const double tol = o.rimToleranceMm + 2.0 * medianOf(gaps);
	std::sort(reach.begin(), reach.end(), std::greater<>());
	const size_t k = static_cast<size_t>(std::ceil(0.05 * reach.size())) - 1;
	const double edge = reach[std::min(k, reach.size() - 1)];
	out.edgeS = sign * edge;
	/* The end is the section's topmost (bottommost) point, at a radius off the axis. */
	std::vector<double> zAll, zEnd, rEnd;
	zAll.reserve(pts.size());
	for (size_t i = 0; i < pts.size(); i++) {
		zAll.push_back(sign * pts[i].q.y());
		if (sign * s[i] >= edge - tol - radius) {
			zEnd.push_back(sign * pts[i].q.y());
			rEnd.push_back(pts[i].q.x());
		}
	}
	if (zEnd.size() < 5)
		return out;
	const double zTop = percentileOf(zAll, 0.999), zTopEnd = percentileOf(zEnd, 0.99);
	if (zTopEnd < zTop - tol || medianOf(rEnd) < o.minRimRadiusMm)
		return out;
	/* The bins whose edge reaches the end's (within the tolerance), and the angular extent of
	 * the points at their edges, run by run. */
	std::vector<uint8_t> rimBin(kBins, 0);
	int rimBins = 0, start = -1;
	for (int b = 0; b < kBins; b++) {
		rimBin[b] = count[b] >= 5 && second[b] >= edge - tol;
		rimBins += rimBin[b];
		if (!rimBin[b] && start < 0)
			start = b;
	}
	if (rimBins == 0)
		return out;
	if (start < 0) { // every bin: the whole circle
		out.arcDeg = 360.0;
	} else {
		/* Unwrapped from a bin without rim; per run of rim bins, its points' extent. */
		const double origin = -M_PI + start * 2.0 * M_PI / kBins;
		std::vector<double> lo(kBins, 1e300), hi(kBins, -1e300);
		for (size_t i = 0; i < pts.size(); i++) {
			const int b = binOf(pts[i].theta);
			if (!rimBin[b] || sign * s[i] < edge - tol - radius)
				continue;
			const double t = std::fmod(pts[i].theta - origin + 4.0 * M_PI, 2.0 * M_PI);
			const int u = (b - start + kBins) % kBins;
			lo[u] = std::min(lo[u], t);
			hi[u] = std::max(hi[u], t);
		}
		/* The longest run (a gap of up to two bins, a chip out of the lip, does not end
		 * it): a sherd's rim is one stretch; a break that reaches the same height twice is
		 * not. */
		double arc = 0.0;
		for (int u = 0; u < kBins;) {
			if (lo[u] > hi[u]) {
				u++;
				continue;
			}
			const double a = lo[u];
			double b = hi[u];
			int gap = 0;
			for (u++; u < kBins && gap <= 2; u++) {
				if (lo[u] <= hi[u]) {
					b = hi[u];
					gap = 0;
				} else
					gap++;
			}
			arc = std::max(arc, b - a);
		}
		out.arcDeg = arc / kDeg;
	}
	out.rim = out.arcDeg >= std::max(o.minRimArcDeg, o.minRimArcShare * arcDeg);
	return out;
}

/* |remainder(a - b, 2 pi)|, the same double: within 3 pi the remainder is the difference less
 * at most one turn, which a subtraction gives exactly (it is representable); beyond, the
 * library's. */
inline double angleApart(double a, double b)
{
	const double x = std::abs(a - b);
	if (x <= M_PI)
		return x;
	return x < 3.0 * M_PI ? std::abs(x - 2.0 * M_PI) : std::abs(std::remainder(x, 2.0 * M_PI));
}

/* The points that make the section: a fragment's all, a whole vessel's within the band about
 * the meridian. */
std::vector<HalfPoint> sectionPoints(
    const std::vector<HalfPoint> &all, double arcDeg, const RecordOptions &o)
{
	if (arcDeg < kWholeArcDeg && o.bandDeg <= 0.0)
		return all;
	double band = o.bandDeg > 0.0 ? o.bandDeg : 5.0;
	/* Each point's angle from the meridian, once for all the widenings. */
	std::vector<double> off(all.size());
	const double meridian = o.meridianDeg * kDeg;
	for (size_t i = 0; i < all.size(); i++)
		off[i] = angleApart(all[i].theta, meridian);
	std::vector<HalfPoint> out;
	for (int attempt = 0; attempt < 6; attempt++, band *= 1.5) {
		out.clear();
		for (size_t i = 0; i < all.size(); i++)
			if (off[i] <= band * kDeg)
				out.push_back(all[i]);
		if (out.size() >= 2000 || o.bandDeg > 0.0)
			break;
	}
	return out;
}

/* One profile line: per step of arc, the mean position of the face's points within 3 robust
 * sigmas of their median offset. */
struct LineSamples {
	std::vector<Eigen::Vector2d> p;
	std::vector<double> s, d;
	std::vector<int> bin;
	std::vector<double> scatter;
};

LineSamples profileLine(const std::vector<HalfPoint> &pts, const std::vector<double> &s,
    const std::vector<double> &d, const std::vector<uint8_t> &face, Face which, double s0,
    double step, int nb)
{
	std::vector<std::vector<uint32_t>> bins(nb);
	for (size_t i = 0; i < pts.size(); i++) {
		if (face[i] != static_cast<uint8_t>(which))
			continue;
		const int b = static_cast<int>((s[i] - s0) / step);
		if (b >= 0 && b < nb)
			bins[b].push_back(static_cast<uint32_t>(i));
	}
	std::vector<double> counts;
	for (const auto &b : bins)
		if (!b.empty())
			counts.push_back(double(b.size()));
	const double minCount = std::max(3.0, 0.1 * medianOf(counts));
	LineSamples out;
	for (int b = 0; b < nb; b++) {
		if (bins[b].size() < minCount)
			continue;
		std::vector<double> dv;
		for (uint32_t i : bins[b])
			dv.push_back(d[i]);
		const double med = medianOf(dv);
		std::vector<double> dev;
		for (double v : dv)
			dev.push_back(std::abs(v - med));
		const double sigma = 1.4826 * medianOf(dev);
		const double cut = std::max(3.0 * sigma, 0.05);
		Eigen::Vector2d sum = Eigen::Vector2d::Zero();
		double ss = 0.0, sd = 0.0;
		int n = 0;
		for (uint32_t i : bins[b])
			if (std::abs(d[i] - med) <= cut) {
				sum += pts[i].q;
				ss += s[i];
				sd += d[i];
				n++;
			}
		if (n == 0)
			continue;
		out.p.push_back(sum / n);
		out.s.push_back(ss / n);
		out.d.push_back(sd / n);
		out.bin.push_back(b);
		out.scatter.push_back(sigma / std::sqrt(double(n)));
	}
	/* The ends: a bin's mean lies inside it; the line reaches to its face's farthest points
	 * (the second farthest), at most a step on, along its last direction. */
	if (out.p.size() >= 2) {
		double first = 1e300, second = 1e300, last = -1e300, penult = -1e300;
		for (size_t i = 0; i < pts.size(); i++) {
			if (face[i] != static_cast<uint8_t>(which))
				continue;
			if (s[i] < first) {
				second = first;
				first = s[i];
			} else if (s[i] < second)
				second = s[i];
			if (s[i] > last) {
				penult = last;
				last = s[i];
			} else if (s[i] > penult)
				penult = s[i];
		}
		const size_t k = out.p.size() - 1;
		const double ahead = std::clamp(penult - out.s[k], 0.0, step),
			     behind = std::clamp(out.s[0] - second, 0.0, step);
		out.p[k] += ahead * (out.p[k] - out.p[k - 1]).normalized();
		out.s[k] += ahead;
		out.p[0] += behind * (out.p[0] - out.p[1]).normalized();
		out.s[0] -= behind;
	}
	return out;
}

/* The normal of the plane through the 16 nearest of a point's candidates (distance, index),
 * left as it is when fewer than 5. */
void fitNormal(const std::vector<Eigen::Vector3f> &p, std::vector<std::pair<float, uint32_t>> &near,
    Eigen::Vector3f &normal)
{
	const size_t k = std::min<size_t>(16, near.size());
	if (k < 5)
		return;
	/* The k smallest in order (as a partial sort leaves them: the pairs are all distinct), by a
	 * selection and a sort of the k (a partial sort's heap cost twice as much). */
	if (k < near.size())
		std::nth_element(near.begin(), near.begin() + (k - 1), near.end());
	std::sort(near.begin(), near.begin() + k);
	Eigen::Vector3d mean = Eigen::Vector3d::Zero();
	for (size_t j = 0; j < k; j++)
		mean += p[near[j].second].cast<double>();
	mean /= double(k);
	Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
	for (size_t j = 0; j < k; j++) {
		const Eigen::Vector3d d = p[near[j].second].cast<double>() - mean;
		cov += d * d.transpose();
	}
	Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
	eig.computeDirect(cov);
	if (eig.eigenvalues()(1) > 0.0)
		normal = eig.eigenvectors().col(0).normalized().cast<float>();
}

/* Unoriented normals by the plane through each point's 16 nearest neighbours (the estimation
 * PCL's NormalEstimation makes), without PCL: the unfolding's command does not load it. The
 * neighbours are looked for in a voxel grid of 2.5 point spacings (the spacing from the voxels a
 * coarse grid finds occupied: a surface's area). */
std::vector<Eigen::Vector3f> planeNormals(const std::vector<Eigen::Vector3f> &p)
{
	std::vector<Eigen::Vector3f> normals(p.size(), Eigen::Vector3f::Zero());
	if (p.size() < 5)
		return normals;
	Eigen::Vector3f lo = p[0], hi = p[0];
	for (const auto &q : p) {
		lo = lo.cwiseMin(q);
		hi = hi.cwiseMax(q);
	}
	const double diag = std::max(1e-6, double((hi - lo).norm()));
	auto keyOf = [&](const Eigen::Vector3f &q, double h) {
		const int64_t x = static_cast<int64_t>((q.x() - lo.x()) / h),
			      y = static_cast<int64_t>((q.y() - lo.y()) / h),
			      z = static_cast<int64_t>((q.z() - lo.z()) / h);
		return (x * 1000003 + y) * 1000033 + z;
	};
	std::vector<int64_t> keys(p.size());
	const double h0 = diag / 200.0;
	for (size_t i = 0; i < p.size(); i++)
		keys[i] = keyOf(p[i], h0);
	std::sort(keys.begin(), keys.end());
	const double occupied = double(std::unique(keys.begin(), keys.end()) - keys.begin());
	const double spacing = std::sqrt(1.5 * occupied * h0 * h0 / double(p.size()));
	const double h = std::max(2.5 * spacing, 1e-6);
	/* The points sorted by their voxel. */
	std::vector<std::pair<int64_t, uint32_t>> order(p.size());
	for (size_t i = 0; i < p.size(); i++)
		order[i] = {keyOf(p[i], h), static_cast<uint32_t>(i)};
	std::sort(order.begin(), order.end());
	auto cellOf
	    = [&](int64_t x, int64_t y, int64_t z) { return (x * 1000003 + y) * 1000033 + z; };
	std::vector<std::pair<float, uint32_t>> near;
	/* The points cell by cell (the order's runs): the 27 cells about a point are its cell's, so
	 * their runs are looked up once a cell. The three cells along z of a column are consecutive
	 * keys: one run of the order. The k nearest are the same whatever the order they are found
	 * in (sorted by distance, then index). */
	std::array<std::pair<size_t, size_t>, 9> runs;
	for (size_t at = 0; at < order.size();) {
		const uint32_t i0 = order[at].second;
		const int64_t x = static_cast<int64_t>((p[i0].x() - lo.x()) / h),
			      y = static_cast<int64_t>((p[i0].y() - lo.y()) / h),
			      z = static_cast<int64_t>((p[i0].z() - lo.z()) / h);
		int r = 0;
		for (int dx = -1; dx <= 1; dx++)
			for (int dy = -1; dy <= 1; dy++, r++) {
				const int64_t first = cellOf(x + dx, y + dy, z - 1), last = first + 2;
				auto b = std::lower_bound(
				    order.begin(), order.end(), std::make_pair(first, uint32_t(0)));
				auto e = b;
				while (e != order.end() && e->first <= last)
					++e;
				runs[r] = {static_cast<size_t>(b - order.begin()), static_cast<size_t>(e - order.begin())};
			}
		const int64_t cell = order[at].first;
		for (; at < order.size() && order[at].first == cell; at++) {
			const uint32_t i = order[at].second;
			near.clear();
			for (const auto &[b, e] : runs)
				for (size_t j = b; j < e; j++)
					near.push_back({(p[order[j].second] - p[i]).squaredNorm(), order[j].second});
			fitNormal(p, near, normals[i]);
		}
	}
	return normals;
}


void turnOver(const std::vector<Eigen::Vector3f> &points, AxisResult &axis)
{
	const Eigen::Vector3d d = axis.direction.normalized();
	double highest = -1e300;
	for (const auto &p : points)
		highest = std::max(highest, (p.cast<double>() - axis.origin).dot(d));
	if (points.empty())
		highest = 0.0;
	axis.origin += highest * d;
	axis.direction = -axis.direction;
}

} // namespace

const char *orientationName(Orientation o)
{
	switch (o) {
	case Orientation::Rim:
		return "rim";
	case Orientation::Flipped:
		return "flipped";
	case Orientation::Input:
		break;
	}
	return "input";
}

namespace
{

/* The faces of a section's points: the unfolding's when it has them (and the counts over the
 * drawn parts of the cloud), else classified from the points' normals (the cloud's, or fitted to
 * planes of their neighbours). */
Status sectionFaces(const cloud::PointCloud &cloud, const AxisResult &axis,
    const std::vector<uint8_t> *faces, const std::vector<uint8_t> *part,
    const std::vector<HalfPoint> &pts, std::vector<uint8_t> &face, size_t counts[3])
{
	face.assign(pts.size(), static_cast<uint8_t>(Face::Exterior));
	if (faces && faces->size() == cloud.size()) {
		for (size_t i = 0; i < pts.size(); i++)
			face[i] = (*faces)[pts[i].index];
		for (size_t i = 0; i < cloud.size(); i++)
			if (!part || part->size() != cloud.size() || drawnPart((*part)[i]))
				counts[std::min<uint8_t>((*faces)[i], 2)]++;
	} else {
		std::vector<Eigen::Vector3f> p(pts.size()), n;
		for (size_t i = 0; i < pts.size(); i++)
			p[i] = cloud.points[pts[i].index];
		FaceOptions fo;
		if (cloud.hasNormals()) {
			n.resize(pts.size());
			for (size_t i = 0; i < pts.size(); i++)
				n[i] = cloud.normals[pts[i].index];
			fo.normalsOriented = true;
		} else {
			n = planeNormals(p);
		}
		const FaceResult fr = classifyFaces(p, n, axis.origin, axis.direction, fo);
		if (!fr.status.ok())
			return fr.status;
		face = fr.face;
		counts[0] = fr.exterior;
		counts[1] = fr.interior;
		counts[2] = fr.breaks;
	}
	return {};
}

/* The rim: the section's upper end, tested on all points (a whole vessel's too, projected onto
 * its meridian's line); its diameter, arc and EVE, and their sd from the axis' and the lip's. */
void recordRim(const std::vector<HalfPoint> &all, const std::vector<HalfPoint> &pts,
    const std::vector<double> &s, const MidLine &line, double radius, const LineSamples &ext,
    const AxisResult &axis, const RecordOptions &o, SherdRecord &rec)
{
	const double zMin = rec.zMinMm, zMax = rec.zMaxMm;
	/* A fragment's ends are tested on the section's own points; a whole vessel's on all the
	 * points about it near its top and bottom (within 10 mm: only they can be at an end that is
	 * the topmost or bottommost point), projected on the line here. */
	std::vector<HalfPoint> endPts;
	std::vector<double> endS;
	if (!rec.fragment) {
		double zLo = 1e300, zHi = -1e300;
		for (const auto &p : all) {
			zLo = std::min(zLo, p.q.y());
			zHi = std::max(zHi, p.q.y());
		}
		for (const auto &p : all)
			if (p.q.y() > zHi - 10.0 || p.q.y() < zLo + 10.0)
				endPts.push_back(p);
		endS.resize(endPts.size());
		std::vector<double> endD(endPts.size());
		line.projectAll(
		    endPts.size(), [&](size_t i) -> const Eigen::Vector2d & { return endPts[i].q; },
		    endS.data(), endD.data());
	}
	const std::vector<HalfPoint> &rimPts = rec.fragment ? pts : endPts;
	const std::vector<double> &rimS = rec.fragment ? s : endS;
	const EndTest top = testEnd(rimPts, rimS, true, rec.arcDeg, radius, o);
	const EndTest bottom = testEnd(rimPts, rimS, false, rec.arcDeg, radius, o);
	rec.rimAtBottom = bottom.rim && !top.rim;
	if (top.rim) {
		rec.rim = true;
		rec.rimRadiusMm = ext.p.back().x();
		rec.rimZMm = ext.p.back().y();
		rec.rimDiameterMm = 2.0 * rec.rimRadiusMm;
		rec.rimArcDeg = std::min(top.arcDeg, 360.0);
		rec.rimEve = rec.rimArcDeg / 360.0;
		/* The sd: the axis' across it at the rim's height (its sd at the middle and its
		 * direction's over the lever), and the lip's own scatter. */
		const double lever = rec.rimZMm - 0.5 * (zMin + zMax);
		const double sdAxis = std::hypot(axis.sdMm, axis.sdDeg * kDeg * lever);
		const double sdLip = ext.scatter.back();
		rec.rimDiameterSdMm = 2.0 * std::hypot(sdAxis, sdLip);
	}
}

} // namespace

SherdRecord recordSherd(const cloud::PointCloud &cloud, const AxisResult &axis,
    const std::vector<uint8_t> *faces, const std::vector<uint8_t> *part, const RecordOptions &o)
{
	SherdRecord rec;
	if (!(o.stepMm > 0.0) || !(o.rimToleranceMm >= 0.0) || o.maxPoints == 0) {
		rec.status = {StatusCode::InvalidArgument,
		    "recordSherd: stepMm and maxPoints must be positive"};
		return rec;
	}
	/* Up to 4 x maxPoints for the arc, a whole vessel's band and its rim; the section of a
	 * fragment from maxPoints of them (the faces' normals cost most). */
	const std::vector<HalfPoint> all = toHalfPlane(cloud.points, axis, part, 4 * o.maxPoints);
	if (all.size() < 50) {
		rec.status = {StatusCode::TooFewPoints,
		    "too few points for the profile: " + std::to_string(all.size())};
		return rec;
	}
	{
		std::vector<double> theta;
		theta.reserve(all.size());
		for (const auto &p : all)
			theta.push_back(p.theta);
		rec.arcDeg = coveredArcDeg(std::move(theta));
	}
	rec.fragment = rec.arcDeg < kWholeArcDeg;
	std::vector<HalfPoint> pts = sectionPoints(all, rec.arcDeg, o);
	if (pts.size() > o.maxPoints) {
		const size_t stride = (pts.size() + o.maxPoints - 1) / o.maxPoints;
		size_t k = 0;
		for (size_t i = 0; i < pts.size(); i += stride)
			pts[k++] = pts[i];
		pts.resize(k);
	}
	rec.pointsUsed = pts.size();
	if (pts.size() < 50) {
		rec.status = {StatusCode::TooFewPoints,
		    "too few points in the profile's band: " + std::to_string(pts.size())};
		return rec;
	}
	/* The faces of the section's points. */
	std::vector<uint8_t> face;
	if (Status st = sectionFaces(cloud, axis, faces, part, pts, face, rec.faceCounts); !st.ok()) {
		rec.status = st;
		return rec;
	}
	/* The wall's middle line, each point's arc and offset along it. */
	std::vector<Eigen::Vector2d> q(pts.size());
	for (size_t i = 0; i < pts.size(); i++)
		q[i] = pts[i].q;
	/* The line is walked along the exterior face's points (one thin curve: a disc's principal
	 * direction follows it at any thickness of the wall), else through the whole section. */
	std::vector<Eigen::Vector2d> qe;
	for (size_t i = 0; i < pts.size(); i++)
		if (face[i] == static_cast<uint8_t>(Face::Exterior))
			qe.push_back(q[i]);
	double wall = 0.0, radius = 3.0;
	MidLine line = walkMidLine(qe, radius);
	if (line.vertices().size() < 3)
		line = sectionLine(q, wall, radius);
	orderUp(line);
	if (!line.ok()) {
		rec.status = {StatusCode::NotRotational,
		    "the section is too small to draw: its points do not make a wall"};
		return rec;
	}
	std::vector<double> s(pts.size()), d(pts.size());
	double sLo = 1e300, sHi = -1e300;
	line.projectAll(
	    q.size(), [&](size_t i) -> const Eigen::Vector2d & { return q[i]; }, s.data(), d.data());
	for (size_t i = 0; i < pts.size(); i++) {
		if (face[i] != static_cast<uint8_t>(Face::Break)) {
			sLo = std::min(sLo, s[i]);
			sHi = std::max(sHi, s[i]);
		}
	}
	if (!(sHi > sLo)) {
		rec.status
		    = {StatusCode::NotRotational, "the section has no exterior or interior face"};
		return rec;
	}
	const int nb = std::clamp(static_cast<int>((sHi - sLo) / o.stepMm) + 1, 1, 1000000);
	LineSamples ext = profileLine(pts, s, d, face, Face::Exterior, sLo, o.stepMm, nb);
	LineSamples inn = profileLine(pts, s, d, face, Face::Interior, sLo, o.stepMm, nb);
	if (ext.p.size() < 2) {
		rec.status
		    = {StatusCode::NotRotational, "the section's exterior face has too few points"};
		return rec;
	}
	rec.twoFaces = inn.p.size() >= 2;
	rec.exterior = ext.p;
	if (rec.twoFaces)
		rec.interior = inn.p;
	/* Thickness: per step where both lines have a sample, the distance between them across the
	 * middle line. */
	if (rec.twoFaces) {
		std::vector<double> t;
		size_t j = 0;
		for (size_t i = 0; i < ext.bin.size(); i++) {
			while (j < inn.bin.size() && inn.bin[j] < ext.bin[i])
				j++;
			if (j < inn.bin.size() && inn.bin[j] == ext.bin[i])
				t.push_back(std::abs(ext.d[i] - inn.d[j]));
		}
		if (!t.empty()) {
			rec.thicknessMinMm = *std::min_element(t.begin(), t.end());
			rec.thicknessMaxMm = *std::max_element(t.begin(), t.end());
			rec.thicknessMedianMm = medianOf(t);
		}
	}
	double zMin = 1e300, zMax = -1e300;
	for (const auto *l : {&rec.exterior, &rec.interior})
		for (const auto &p : *l) {
			zMin = std::min(zMin, p.y());
			zMax = std::max(zMax, p.y());
		}
	rec.zMinMm = zMin;
	rec.zMaxMm = zMax;
	rec.heightMm = zMax - zMin;

	/* The rim: the section's upper end (recordRim). */
	recordRim(all, pts, s, line, radius, ext, axis, o, rec);
	return rec;
}

Orientation orientAxis(
    const std::vector<Eigen::Vector3f> &points, AxisResult &axis, bool flip, const RecordOptions &o)
{
	Orientation result = Orientation::Input;
	/* A probe first: every 16th of the sample's points. Its arc is at most the sample's (more
	 * points only narrow the gaps), so a probe all around is a whole vessel's, with no rim to
	 * put up, and the sample is not needed. */
	constexpr size_t kSample = 20000, kProbeEvery = 16;
	{
		const size_t stride = std::max<size_t>(1, (points.size() + kSample - 1) / kSample);
		const Eigen::Matrix3d R = alignedFrame(axis.direction.normalized());
		std::vector<double> theta;
		theta.reserve(points.size() / (stride * kProbeEvery) + 1);
		for (size_t i = 0; i < points.size(); i += stride * kProbeEvery) {
			const Eigen::Vector3d a = R * (points[i].cast<double>() - axis.origin);
			theta.push_back(std::atan2(a.y(), a.x()));
		}
		if (theta.size() >= 50 && coveredArcDeg(std::move(theta)) >= kWholeArcDeg) {
			if (flip) {
				turnOver(points, axis);
				result = Orientation::Flipped;
			}
			return result;
		}
	}
	const std::vector<HalfPoint> pts = toHalfPlane(points, axis, nullptr, kSample);
	std::vector<double> theta;
	for (const auto &p : pts)
		theta.push_back(p.theta);
	const double arc = coveredArcDeg(std::move(theta));
	if (pts.size() >= 50 && arc < kWholeArcDeg) {
		std::vector<Eigen::Vector2d> q(pts.size());
		for (size_t i = 0; i < pts.size(); i++)
			q[i] = pts[i].q;
		double wall = 0.0, radius = 0.0;
		const MidLine line = sectionLine(q, wall, radius);
		if (line.ok()) {
			std::vector<double> s(pts.size()), dd(pts.size());
			line.projectAll(
			    q.size(), [&](size_t i) -> const Eigen::Vector2d & { return q[i]; }, s.data(), dd.data());
			const bool top = testEnd(pts, s, true, arc, radius, o).rim;
			const bool bottom = testEnd(pts, s, false, arc, radius, o).rim;
			if (top)
				result = Orientation::Rim;
			else if (bottom) {
				turnOver(points, axis);
				result = Orientation::Rim;
			}
		}
	}
	if (flip) {
		turnOver(points, axis);
		result = Orientation::Flipped;
	}
	return result;
}

} // namespace relicscan::unfold
