/* meanNeighbourDistances against a brute-force search (every pair), to the last bit, and against
 * PCL's k-d tree on a voxelised surface; the cell size never changes the figures. */
#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_types.h>

#include "relicscan/sl/neighbour_distances.h"

using namespace relicscan;

namespace {

/* Each point's k + 1 nearest by trying every point (FLANN's float sum of squares), sorted, the
 * square roots of the last k averaged. */
std::vector<float> bruteForce(const std::vector<Eigen::Vector3f> &pts, int k)
{
	std::vector<float> out(pts.size());
	std::vector<float> d(pts.size());
	for (size_t i = 0; i < pts.size(); ++i) {
		for (size_t j = 0; j < pts.size(); ++j) {
			float r = 0.0f, e = pts[i].x() - pts[j].x();
			r += e * e;
			e = pts[i].y() - pts[j].y();
			r += e * e;
			e = pts[i].z() - pts[j].z();
			r += e * e;
			d[j] = r;
		}
		std::partial_sort(d.begin(), d.begin() + k + 1, d.end());
		double sum = 0.0;
		for (int j = 1; j <= k; ++j)
			sum += std::sqrt(d[static_cast<size_t>(j)]);
		out[i] = static_cast<float>(sum / k);
	}
	return out;
}

/* A wavy cylinder's surface sampled at random, stray points around it, and a few duplicates. */
std::vector<Eigen::Vector3f> testCloud(uint32_t seed, size_t n)
{
	std::mt19937 rng(seed);
	std::uniform_real_distribution<float> a(-3.14159f, 3.14159f), z(0.0f, 30.0f), u(-40.0f, 40.0f);
	std::vector<Eigen::Vector3f> p;
	for (size_t i = 0; i < n; ++i) {
		const float t = a(rng), h = z(rng), r = 20.0f + std::sin(3.0f * t) + 0.2f * std::sin(h);
		p.emplace_back(r * std::cos(t), r * std::sin(t), h);
	}
	for (int i = 0; i < 50; ++i)
		p.emplace_back(u(rng), u(rng), u(rng) + 15.0f);
	for (int i = 0; i < 20; ++i)
		p.push_back(p[static_cast<size_t>(i) * 7]);
	return p;
}

TEST(NeighbourDistances, EqualABruteForceSearchToTheBitForAnyCell)
{
	const std::vector<Eigen::Vector3f> pts = testCloud(3, 3000);
	for (int k : {1, 8, 16}) {
		const std::vector<float> truth = bruteForce(pts, k);
		for (double cell : {0.0, 0.3, 2.0, 15.0, 200.0}) {
			sl::NeighbourDistanceOptions o;
			o.k = k;
			o.cellMm = cell;
			const sl::NeighbourDistanceResult r = sl::meanNeighbourDistances(pts, o);
			ASSERT_EQ(r.meanDistance.size(), pts.size());
			EXPECT_GT(r.cellMm, 0.0);
			size_t differ = 0;
			for (size_t i = 0; i < pts.size(); ++i)
				differ += r.meanDistance[i] != truth[i];
			EXPECT_EQ(differ, 0u) << "k " << k << ", cell " << cell << " mm (used " << r.cellMm << ")";
		}
	}
}

TEST(NeighbourDistances, EqualPclsKdTreeOnAVoxelisedSurface)
{
	/* Points on a 0.25 mm grid over a wavy patch, as a voxelised view is. */
	std::vector<Eigen::Vector3f> pts;
	for (int i = 0; i < 240; ++i)
		for (int j = 0; j < 160; ++j) {
			const float x = 0.25f * i, y = 0.25f * j;
			pts.emplace_back(x, y, 2.0f * std::sin(0.2f * x) * std::cos(0.15f * y));
		}
	auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
	for (const auto &p : pts)
		cloud->push_back({p.x(), p.y(), p.z()});
	pcl::KdTreeFLANN<pcl::PointXYZ> tree(false);
	tree.setInputCloud(cloud);
	const int k = 16;
	sl::NeighbourDistanceOptions o;
	o.k = k;
	o.cellMm = 0.75;
	const std::vector<float> got = sl::meanNeighbourDistances(pts, o).meanDistance;
	pcl::Indices idx(k + 1);
	std::vector<float> d(k + 1);
	size_t differ = 0;
	for (size_t i = 0; i < pts.size(); ++i) {
		ASSERT_EQ(tree.nearestKSearch(static_cast<int>(i), k + 1, idx, d), k + 1);
		double sum = 0.0;
		for (int j = 1; j <= k; ++j)
			sum += std::sqrt(d[static_cast<size_t>(j)]);
		differ += got[i] != static_cast<float>(sum / k);
	}
	EXPECT_EQ(differ, 0u) << "of " << pts.size();
}

TEST(NeighbourDistances, TooFewPointsGiveZeros)
{
	const std::vector<Eigen::Vector3f> pts = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
	sl::NeighbourDistanceOptions o;
	o.k = 3;
	const std::vector<float> r = sl::meanNeighbourDistances(pts, o).meanDistance;
	ASSERT_EQ(r.size(), 3u);
	EXPECT_EQ(r[0], 0.0f);
	o.k = 2;
	const std::vector<float> two = sl::meanNeighbourDistances(pts, o).meanDistance;
	EXPECT_FLOAT_EQ(two[0], 1.0f);
	EXPECT_FLOAT_EQ(two[1], static_cast<float>((1.0 + std::sqrt(2.0)) / 2.0));
}

} // namespace
