#include "relicscan/unfold/sherd_faces.h"

/* estimateNormals, apart from classifyFaces: PCL's features and search are linked only into what
 * calls it (the unfolding's command does not: it starts without loading PCL). */
#include <algorithm>
#include <limits>

#include <opencv2/core/utility.hpp>
#include <pcl/features/normal_3d.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

namespace relicscan::unfold
{

std::vector<Eigen::Vector3f> estimateNormals(
    const std::vector<Eigen::Vector3f> &points, const NormalOptions &options)
{
	std::vector<Eigen::Vector3f> normals(points.size(), Eigen::Vector3f::Zero());
	if (points.size() < 3)
		return normals;
	pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
	cloud->resize(points.size());
	for (size_t i = 0; i < points.size(); i++)
		(*cloud)[i] = pcl::PointXYZ(points[i].x(), points[i].y(), points[i].z());
	/* PCL's plane through each point's k nearest neighbours (its NormalEstimation, point by point:
	 * the same search and the same plane), on OpenCV's threads: PCL's OpenMP team of its own beside
	 * them made the two pools take turns at the two cores (BM_Sherd 450 to 700 ms from run to
	 * run). No viewpoint flip: the sign is left arbitrary (a viewpoint would orient the interior
	 * face the wrong way). */
	pcl::search::KdTree<pcl::PointXYZ> tree;
	tree.setInputCloud(cloud);
	const int k = std::clamp(options.neighbours, 3, static_cast<int>(points.size()));
	cv::parallel_for_(cv::Range(0, static_cast<int>(points.size())), [&](const cv::Range &range) {
		pcl::Indices near(k);
		std::vector<float> dist(k);
		for (int i = range.start; i < range.end; i++) {
			Eigen::Vector4f plane;
			float curvature = 0.0f;
			if (tree.nearestKSearch(*cloud, i, k, near, dist) == 0
			    || !pcl::computePointNormal(*cloud, near, plane, curvature))
				continue;
			const Eigen::Vector3f n(plane[0], plane[1], plane[2]);
			if (n.allFinite() && n.norm() > 0.5f)
				normals[i] = n.normalized();
		}
	});
	return normals;
}

} // namespace relicscan::unfold
