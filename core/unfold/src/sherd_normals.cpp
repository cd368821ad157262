#include "relicscan/unfold/sherd_faces.h"

/* estimateNormals, apart from classifyFaces: PCL's features and search are linked only into what
 * calls it (the unfolding's command does not: it starts without loading PCL). */
#include <algorithm>
#include <limits>

#include <pcl/features/normal_3d_omp.h>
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
	pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> estimation(2);
	estimation.setInputCloud(cloud);
	estimation.setSearchMethod(
	    pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
	estimation.setKSearch(std::clamp(options.neighbours, 3, static_cast<int>(points.size())));
	/* No viewpoint flip: the sign is left arbitrary (the viewpoint would orient the interior
	 * face the wrong way). */
	estimation.setViewPoint(std::numeric_limits<float>::quiet_NaN(), 0.0f, 0.0f);
	pcl::PointCloud<pcl::Normal> out;
	estimation.compute(out);
	for (size_t i = 0; i < points.size(); i++) {
		const Eigen::Vector3f n(out[i].normal_x, out[i].normal_y, out[i].normal_z);
		if (n.allFinite() && n.norm() > 0.5f)
			normals[i] = n.normalized();
	}
	return normals;
}

} // namespace relicscan::unfold
