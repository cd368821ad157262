#pragma once

#include <string>
#include <string_view>

#include "relicscan/cloud/point_cloud.h"
#include "relicscan/common/status.h"

namespace relicscan::cloud
{

/* The length unit of an input cloud; relicscan works in millimetres. */
enum class LengthUnit { Millimetre, Centimetre, Metre };

/* "mm", "cm", "m"; false for anything else. */
bool parseLengthUnit(std::string_view name, LengthUnit &unit);
const char *lengthUnitName(LengthUnit unit); // "mm", "cm", "m"
double millimetresPer(LengthUnit unit); // 1, 10, 1000

/* Multiplies every point by factor (colours and normals are left as they are); 1 leaves the cloud
 * untouched. */
void scaleCloud(PointCloud &cloud, double factor);

/* The cloud's size across: the largest side of its bounding box, the farthest 1 in 1,000 points
 * at either end of each axis left out (of at most 20,000 points spread over the cloud), so one
 * stray point does not make a relic metres wide. 0 for an empty cloud. */
double cloudAcrossMm(const PointCloud &cloud);

/* What a relic measures (mm): a cloud outside is in other units than the ones it was read in. */
constexpr double kRelicAcrossAtLeastMm = 1.0, kRelicAcrossAtMostMm = 5000.0;

/* Ok when the cloud, already scaled to millimetres from `given`, is 1 mm to 5 m across; else
 * BadInput with one line that names its size and, when another unit brings it within that range,
 * the option to use: "the cloud is 0.16 mm across: is it in metres? use --units m". */
Status checkCloudExtent(const PointCloud &cloud, LengthUnit given);

/* The same for a size across already measured (a mesh's vertices: cloudAcrossMm). */
Status checkExtent(double acrossMm, LengthUnit given);

} // namespace relicscan::cloud
