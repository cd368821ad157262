/* The PCD reader module (librelicscan_pcd.so): PCL's PCDReader, loaded by readCloud on the first
 * .pcd so that PCL's I/O library (and VTK behind it) is not loaded by every command. */
#include <algorithm>
#include <filesystem>
#include <string>

#include <pcl/PCLPointCloud2.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/plugin.h"
#include "relicscan/common/status.h"

using relicscan::StatusCode;
using relicscan::cloud::PointCloud;

namespace {

int readPcd(const char *file, PointCloud *out, std::string *error)
{
	const std::filesystem::path path(file);
	PointCloud &cloud = *out;
	auto fail = [&](StatusCode code, std::string message) {
		*error = std::move(message);
		return static_cast<int>(code);
	};
	pcl::PCLPointCloud2 blob;
	pcl::PCDReader reader;
	pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
	if (reader.read(path.string(), blob) < 0)
		return fail(StatusCode::BadInput, "PCD file " + path.string() + " is malformed or truncated");
	auto hasField = [&](const char *name) {
		return std::any_of(blob.fields.begin(), blob.fields.end(),
				   [&](const pcl::PCLPointField &f) { return f.name == name; });
	};
	if (!hasField("x") || !hasField("y") || !hasField("z"))
		return fail(StatusCode::BadInput, "PCD file has no x, y, z fields");
	size_t n = static_cast<size_t>(blob.width) * blob.height;
	if (n == 0)
		return fail(StatusCode::BadInput, "PCD file has no points");
	if (hasField("rgb") || hasField("rgba")) {
		pcl::PointCloud<pcl::PointXYZRGB> pc;
		pcl::fromPCLPointCloud2(blob, pc);
		cloud.points.reserve(pc.size());
		cloud.colors.reserve(pc.size());
		for (const auto &pt : pc) {
			cloud.points.emplace_back(pt.x, pt.y, pt.z);
			cloud.colors.push_back({pt.r, pt.g, pt.b});
		}
	} else {
		pcl::PointCloud<pcl::PointXYZ> pc;
		pcl::fromPCLPointCloud2(blob, pc);
		cloud.points.reserve(pc.size());
		for (const auto &pt : pc)
			cloud.points.emplace_back(pt.x, pt.y, pt.z);
	}
	if (hasField("normal_x") && hasField("normal_y") && hasField("normal_z")) {
		pcl::PointCloud<pcl::Normal> pn;
		pcl::fromPCLPointCloud2(blob, pn);
		cloud.normals.reserve(pn.size());
		for (const auto &nn : pn)
			cloud.normals.emplace_back(nn.normal_x, nn.normal_y, nn.normal_z);
	}
	return 0;
}

} // namespace

RELICSCAN_PLUGIN_EXPORT int relicscanReadPcd(const char *file, PointCloud *out, std::string *error)
{
	try {
		return readPcd(file, out, error);
	} catch (const std::exception &e) {
		*error = std::string("PCD file ") + file + ": " + e.what();
		return static_cast<int>(StatusCode::BadInput);
	}
}
