#include "relicscan/sl/merge_views.h"

#include <cmath>
#include <algorithm>

#include <Eigen/Geometry>
#include <pcl/common/centroid.h>
#include <pcl/common/eigen.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/search/kdtree.h>

#include "relicscan/common/log.h"
#include "relicscan/sl/neighbour_distances.h"

namespace relicscan::sl {

namespace {

pcl::PointCloud<pcl::PointXYZ>::Ptr toPcl(const cloud::PointCloud &c)
{
	auto p = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
	p->reserve(c.size());
	for (const auto &q : c.points)
		p->push_back({q.x(), q.y(), q.z()});
	return p;
}

/* Points with normals from their 12 nearest neighbours (the plane of least variance, as PCL's
 * NormalEstimation fits it, but without its library: libpcl_features is 42 MB and costs every
 * command 40 ms at start-up), oriented away from the axis: views of a relic face outwards. */
pcl::PointCloud<pcl::PointNormal>::Ptr withNormals(const cloud::PointCloud &c)
{
	auto xyz = toPcl(c);
	pcl::search::KdTree<pcl::PointXYZ> tree;
	tree.setInputCloud(xyz);
	auto out = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
	out->reserve(c.size());
	pcl::Indices nn;
	std::vector<float> d2;
	for (size_t i = 0; i < c.size(); ++i) {
		if (tree.nearestKSearch((*xyz)[i], 12, nn, d2) < 3)
			continue;
		Eigen::Matrix3f cov;
		Eigen::Vector4f centroid;
		if (pcl::computeMeanAndCovarianceMatrix(*xyz, nn, cov, centroid) < 3)
			continue;
		float lambda = 0.0f;
		Eigen::Vector3f n;
		pcl::eigen33(cov, lambda, n);
		const float trace = cov.trace();
		if (!n.allFinite())
			continue;
		const Eigen::Vector3f &p = c.points[i];
		if (n.x() * p.x() + n.y() * p.y() < 0)
			n = -n;
		pcl::PointNormal q;
		q.x = p.x();
		q.y = p.y();
		q.z = p.z();
		q.normal_x = n.x();
		q.normal_y = n.y();
		q.normal_z = n.z();
		q.curvature = trace > 0.0f ? std::abs(lambda / trace) : 0.0f;
		out->push_back(q);
	}
	return out;
}

void transformInPlace(pcl::PointCloud<pcl::PointNormal> &c, const Eigen::Matrix3f &R, const Eigen::Vector3f &t)
{
	for (auto &q : c) {
		q.getVector3fMap() = R * q.getVector3fMap() + t;
		q.getNormalVector3fMap() = R * q.getNormalVector3fMap();
	}
}

void append(cloud::PointCloud &to, const cloud::PointCloud &from)
{
	/* Colour weights stay beside the colours: a cloud without them counts 1 a point. */
	if (from.hasColorWeights() && to.colorWeights.size() != to.size())
		to.colorWeights.assign(to.size(), 1.0f);
	const bool weights = !to.colorWeights.empty();
	to.points.insert(to.points.end(), from.points.begin(), from.points.end());
	if (from.hasColors())
		to.colors.insert(to.colors.end(), from.colors.begin(), from.colors.end());
	if (weights && from.hasColorWeights())
		to.colorWeights.insert(to.colorWeights.end(), from.colorWeights.begin(), from.colorWeights.end());
	else if (weights)
		to.colorWeights.resize(to.size(), 1.0f);
}

} // namespace

cloud::PointCloud toTurntableFrame(const cloud::PointCloud &cameraPoints, const Calibration &calibration,
				   double turntableRad)
{
	const Pose tc = calibration.turntableFromCamera();
	const Eigen::Matrix3d Rz = Eigen::AngleAxisd(-turntableRad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
	const Eigen::Matrix3f R = (Rz * tc.R).cast<float>();
	const Eigen::Vector3f t = (Rz * tc.t).cast<float>();
	cloud::PointCloud out;
	out.points.reserve(cameraPoints.size());
	for (const auto &p : cameraPoints.points)
		out.points.push_back(R * p + t);
	out.colors = cameraPoints.colors;
	out.colorWeights = cameraPoints.colorWeights;
	return out;
}

cloud::PointCloud cropToRelic(const cloud::PointCloud &in, const MergeOptions &o)
{
	cloud::PointCloud out;
	const bool colours = in.hasColors(), weights = in.hasColorWeights();
	const float r2 = static_cast<float>(o.maxRadiusMm * o.maxRadiusMm);
	for (size_t i = 0; i < in.size(); ++i) {
		const Eigen::Vector3f &p = in.points[i];
		if (p.z() < o.plateMarginMm || p.z() > o.maxHeightMm || p.x() * p.x() + p.y() * p.y() > r2)
			continue;
		out.points.push_back(p);
		if (colours)
			out.colors.push_back(in.colors[i]);
		if (weights)
			out.colorWeights.push_back(in.colorWeights[i]);
	}
	return out;
}

cloud::PointCloud voxelDownsample(const cloud::PointCloud &in, double voxelMm)
{
	if (voxelMm <= 0.0 || in.empty())
		return in;
	VoxelMerger merger(voxelMm);
	merger.fold(in);
	return merger.averages();
}

/* PCL's StatisticalOutlierRemoval (1.13, applyFilterIndices) with its k-nearest-neighbour searches
 * on a grid of cells instead of FLANN's k-d tree (neighbour_distances.h: the same distances to the
 * last bit, 2.5 times faster on a view on one core, spread over OpenCV's threads). The figures are PCL's:
 * each point's mean distance to its meanK nearest neighbours, the mean and the sample standard
 * deviation of those over the cloud, and a point is kept when its mean distance is at most
 * mean + stddevMul * stddev. On one view of the built-in jar (150,000 points, k = 16) PCL's filter
 * was three fifths of the time a scan spends after its last frame. */
cloud::PointCloud removeOutliers(cloud::PointCloud all, const MergeOptions &o)
{
	const int k = o.outlierNeighbours;
	if (k <= 0 || all.size() <= static_cast<size_t>(k) * 2)
		return all;
	NeighbourDistanceOptions no;
	no.k = k;
	no.cellMm = o.voxelMm > 0.0 ? 3.0 * o.voxelMm : 0.0; // about 9 points a cell on a voxelised surface
	const std::vector<float> meanDistance = meanNeighbourDistances(all.points, no).meanDistance;
	const size_t n = all.size();
	double sum = 0.0, squares = 0.0;
	for (size_t i = 0; i < n; ++i) {
		sum += meanDistance[i];
		squares += double(meanDistance[i]) * meanDistance[i];
	}
	const double mean = sum / static_cast<double>(n);
	const double variance = (squares - sum * sum / static_cast<double>(n)) / (static_cast<double>(n) - 1);
	const double threshold = mean + o.outlierStddev * std::sqrt(variance);
	cloud::PointCloud kept;
	kept.points.reserve(all.size());
	if (all.hasColors())
		kept.colors.reserve(all.size());
	for (size_t i = 0; i < n; ++i) {
		if (meanDistance[i] > threshold)
			continue;
		kept.points.push_back(all.points[i]);
		if (all.hasColors())
			kept.colors.push_back(all.colors[i]);
		if (all.hasColorWeights())
			kept.colorWeights.push_back(all.colorWeights[i]);
	}
	return kept;
}

MergeResult mergeTurntableViews(std::vector<cloud::PointCloud> views, const MergeOptions &o)
{
	MergeResult r;
	auto log = log::category("sl");
	for (auto &v : views) {
		r.inputPoints += v.size();
		v = cropToRelic(v, o);
		r.afterCrop += v.size();
	}
	if (o.icp) {
		/* Each view against the union of the others so far, downsampled; point-to-plane (a
		 * point-to-point fit between two samplings of one curved surface slides along it by a
		 * fraction of the sample spacing). */
		r.icp.resize(views.size());
		auto reference = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
		for (size_t k = 0; k < views.size(); ++k) {
			const cloud::PointCloud small = voxelDownsample(views[k], std::max(1.0, o.voxelMm * 4));
			if (small.size() < 100)
				continue;
			auto source = withNormals(small);
			if (k > 0 && !reference->empty()) {
				pcl::IterativeClosestPointWithNormals<pcl::PointNormal, pcl::PointNormal> icp;
				icp.setInputSource(source);
				icp.setInputTarget(reference);
				icp.setMaxCorrespondenceDistance(o.icpMaxCorrespondenceMm);
				icp.setMaximumIterations(50);
				icp.setTransformationEpsilon(1e-10);
				icp.setEuclideanFitnessEpsilon(1e-10);
				pcl::PointCloud<pcl::PointNormal> aligned;
				icp.align(aligned);
				const Eigen::Matrix4f T = icp.getFinalTransformation();
				const Eigen::Matrix3f R = T.block<3, 3>(0, 0);
				const Eigen::Vector3f t = T.block<3, 1>(0, 3);
				IcpOutcome &out = r.icp[k];
				out.converged = icp.hasConverged();
				out.shiftMm = t.norm();
				out.rotationDeg = Eigen::AngleAxisf(R).angle() * 180.0 / M_PI;
				if (out.converged && out.shiftMm <= o.icpMaxShiftMm && out.rotationDeg <= o.icpMaxRotationDeg) {
					for (auto &p : views[k].points)
						p = R * p + t;
					transformInPlace(*source, R, t);
					out.state = IcpOutcome::State::Accepted;
					out.correction = {R.cast<double>(), t.cast<double>()};
					++r.icpAccepted;
				} else {
					log->info("ICP of view {} rejected: shift {:.3f} mm, rotation {:.3f} deg{}", k, out.shiftMm,
						  out.rotationDeg, out.converged ? "" : ", not converged");
					out.state = IcpOutcome::State::Rejected;
					++r.icpRejected;
				}
			}
			*reference += *source;
		}
	}
	cloud::PointCloud all;
	for (const auto &v : views)
		append(all, v);
	views.clear();
	all = voxelDownsample(all, o.voxelMm);
	r.afterVoxel = all.size();
	all = removeOutliers(std::move(all), o);
	r.afterOutliers = all.size();
	r.cloud = std::move(all);
	if (r.cloud.empty())
		r.status = {StatusCode::TooFewPoints, "merge: no points left after cropping and filtering"};
	return r;
}

MergeResult mergeViews(const std::vector<ViewCloud> &views, const Calibration &calibration, const MergeOptions &o)
{
	if (!calibration.hasAxis) {
		MergeResult r;
		r.status = {StatusCode::InvalidArgument, "merge: the calibration has no turntable axis"};
		return r;
	}
	std::vector<cloud::PointCloud> t;
	t.reserve(views.size());
	for (const auto &v : views)
		t.push_back(toTurntableFrame(v.cloud, calibration, v.turntableRad));
	return mergeTurntableViews(std::move(t), o);
}

} // namespace relicscan::sl

namespace relicscan::sl {

/* The voxels as two arrays sorted by voxel key (each view merged in, from the back, in place):
 * no node per voxel to allocate while folding or to free at the end (a hash map's 570,000 nodes
 * took about 100 ms to free after a 24-view scan). A voxel's points are summed in arrival order. */
struct VoxelMerger::Impl {
	struct Acc {
		Eigen::Vector3d sum = Eigen::Vector3d::Zero();
		Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
		uint32_t n = 0;
		/* The colour weighted by the points' colour weights (when every fold had them). */
		Eigen::Vector3f rgbW = Eigen::Vector3f::Zero();
		float w = 0.0f;
	};
	double voxelMm = 0.0;
	std::vector<uint64_t> keys; // sorted, one per voxel
	std::vector<Acc> acc;       // beside keys
	std::vector<std::pair<uint64_t, uint32_t>> view; // a view's (key, index), reused
	bool colours = false, weighted = false, first = true;
	size_t input = 0, cropped = 0;
	cloud::PointCloud raw; // voxelMm 0
};

VoxelMerger::VoxelMerger(double voxelMm) : impl_(std::make_unique<Impl>())
{
	impl_->voxelMm = voxelMm;
}
VoxelMerger::~VoxelMerger() = default;
VoxelMerger::VoxelMerger(VoxelMerger &&) noexcept = default;
VoxelMerger &VoxelMerger::operator=(VoxelMerger &&) noexcept = default;

void VoxelMerger::add(const cloud::PointCloud &points, const MergeOptions &options)
{
	impl_->input += points.size();
	const cloud::PointCloud in = cropToRelic(points, options);
	impl_->cropped += in.size();
	fold(in);
}

void VoxelMerger::fold(const cloud::PointCloud &in)
{
	Impl &m = *impl_;
	if (in.empty())
		return;
	/* Colours count only when every view has them (as in a concatenation). */
	if (m.first) {
		m.colours = in.hasColors();
		m.weighted = in.hasColorWeights();
	} else if (m.colours && !in.hasColors()) {
		m.colours = false;
	}
	if (!in.hasColorWeights())
		m.weighted = false;
	m.first = false;
	if (m.voxelMm <= 0.0) {
		cloud::PointCloud &r = m.raw;
		if (!m.colours)
			r.colors.clear();
		r.points.insert(r.points.end(), in.points.begin(), in.points.end());
		if (m.colours)
			r.colors.insert(r.colors.end(), in.colors.begin(), in.colors.end());
		if (m.weighted)
			r.colorWeights.insert(r.colorWeights.end(), in.colorWeights.begin(), in.colorWeights.end());
		else
			r.colorWeights.clear();
		return;
	}
	const double inv = 1.0 / m.voxelMm;
	auto key = [&](const Eigen::Vector3f &p) {
		const int64_t x = static_cast<int64_t>(std::floor(p.x() * inv)) & 0x1FFFFF;
		const int64_t y = static_cast<int64_t>(std::floor(p.y() * inv)) & 0x1FFFFF;
		const int64_t z = static_cast<int64_t>(std::floor(p.z() * inv)) & 0x1FFFFF;
		return static_cast<uint64_t>(x | (y << 21) | (z << 42));
	};
	/* The view's points by key, each voxel's in arrival order. */
	std::vector<std::pair<uint64_t, uint32_t>> &v = m.view;
	v.resize(in.size());
	for (size_t i = 0; i < in.size(); ++i)
		v[i] = {key(in.points[i]), static_cast<uint32_t>(i)};
	std::sort(v.begin(), v.end());
	/* The voxels this view adds. */
	size_t fresh = 0;
	for (size_t j = 0, i = 0; j < v.size();) {
		const uint64_t k = v[j].first;
		while (i < m.keys.size() && m.keys[i] < k)
			++i;
		fresh += i == m.keys.size() || m.keys[i] != k;
		while (j < v.size() && v[j].first == k)
			++j;
	}
	/* Merged from the back, in place. */
	const size_t old = m.keys.size();
	m.keys.resize(old + fresh);
	m.acc.resize(old + fresh);
	size_t w = old + fresh, i = old, j = v.size();
	while (j > 0) {
		const uint64_t k = v[j - 1].first;
		size_t g = j - 1;
		while (g > 0 && v[g - 1].first == k)
			--g;
		while (i > 0 && m.keys[i - 1] > k) {
			--i;
			--w;
			m.keys[w] = m.keys[i];
			m.acc[w] = m.acc[i];
		}
		--w;
		if (i > 0 && m.keys[i - 1] == k) {
			--i;
			m.acc[w] = m.acc[i];
		} else {
			m.acc[w] = Impl::Acc{};
		}
		m.keys[w] = k;
		Impl::Acc &a = m.acc[w];
		for (size_t e = g; e < j; ++e) {
			const uint32_t p = v[e].second;
			a.sum += in.points[p].cast<double>();
			if (m.colours)
				a.rgb += Eigen::Vector3d(in.colors[p][0], in.colors[p][1], in.colors[p][2]);
			if (m.weighted) {
				const float w = in.colorWeights[p];
				a.rgbW += w * Eigen::Vector3f(in.colors[p][0], in.colors[p][1], in.colors[p][2]);
				a.w += w;
			}
			++a.n;
		}
		j = g;
	}
}

size_t VoxelMerger::inputPoints() const
{
	return impl_->input;
}

size_t VoxelMerger::croppedPoints() const
{
	return impl_->cropped;
}

size_t VoxelMerger::voxels() const
{
	return impl_->voxelMm <= 0.0 ? impl_->raw.size() : impl_->acc.size();
}

cloud::PointCloud VoxelMerger::averages() const
{
	const Impl &m = *impl_;
	if (m.voxelMm <= 0.0)
		return m.raw;
	cloud::PointCloud out;
	out.points.reserve(m.acc.size());
	if (m.colours)
		out.colors.reserve(m.acc.size());
	const bool weighted = m.colours && m.weighted;
	if (weighted)
		out.colorWeights.reserve(m.acc.size());
	/* A voxel none of whose points has a usable colour (weight 0 in every one: grazing light, a
	 * clipped channel, no normal) takes the weighted colour of the voxels within kFillVoxels of it
	 * that have one: its own is a division by a clamped angle, too dark (on the amphora's plain
	 * zones such voxels, of points an HDR bracket decodes at grazing light, made 0.53 % p-p of
	 * luminance from sector to sector instead of 0.29 %). Without any, the plain average. */
	constexpr int kFillVoxels = 2;
	auto neighbourColour = [&](uint64_t k, Eigen::Vector3d &c) {
		const int64_t kx = static_cast<int64_t>(k & 0x1FFFFF), ky = static_cast<int64_t>((k >> 21) & 0x1FFFFF),
			      kz = static_cast<int64_t>((k >> 42) & 0x1FFFFF);
		Eigen::Vector3d sum = Eigen::Vector3d::Zero();
		double w = 0.0;
		for (int dz = -kFillVoxels; dz <= kFillVoxels; ++dz)
			for (int dy = -kFillVoxels; dy <= kFillVoxels; ++dy)
				for (int dx = -kFillVoxels; dx <= kFillVoxels; ++dx) {
					const uint64_t nk = static_cast<uint64_t>(((kx + dx) & 0x1FFFFF) | (((ky + dy) & 0x1FFFFF) << 21) |
										  (((kz + dz) & 0x1FFFFF) << 42));
					const auto it = std::lower_bound(m.keys.begin(), m.keys.end(), nk);
					if (it == m.keys.end() || *it != nk)
						continue;
					const Impl::Acc &b = m.acc[static_cast<size_t>(it - m.keys.begin())];
					sum += b.rgbW.cast<double>();
					w += b.w;
				}
		if (!(w > 0.0))
			return false;
		c = sum / w;
		return true;
	};
	for (size_t v = 0; v < m.acc.size(); ++v) {
		const Impl::Acc &a = m.acc[v];
		out.points.push_back((a.sum / a.n).cast<float>());
		if (weighted)
			out.colorWeights.push_back(a.w);
		if (m.colours) {
			/* Weighted when the points had weights and some of them counted (else all alike). */
			Eigen::Vector3d c = weighted && a.w > 0.0f ? Eigen::Vector3d(a.rgbW.cast<double>() / a.w) : Eigen::Vector3d(a.rgb / a.n);
			if (weighted && !(a.w > 0.0f)) {
				Eigen::Vector3d filled;
				if (neighbourColour(m.keys[v], filled))
					c = filled;
			}
			out.colors.push_back({static_cast<uint8_t>(std::lround(c.x())), static_cast<uint8_t>(std::lround(c.y())),
					      static_cast<uint8_t>(std::lround(c.z()))});
		}
	}
	return out;
}

MergeResult finishMerge(const VoxelMerger &merger, const MergeOptions &o)
{
	MergeResult r;
	r.inputPoints = merger.inputPoints();
	r.afterCrop = merger.croppedPoints();
	cloud::PointCloud all = merger.averages();
	r.afterVoxel = all.size();
	all = removeOutliers(std::move(all), o);
	r.afterOutliers = all.size();
	r.cloud = std::move(all);
	if (r.cloud.empty())
		r.status = {StatusCode::TooFewPoints, "merge: no points left after cropping and filtering"};
	return r;
}

} // namespace relicscan::sl
