#include "cylinder_baseline.h"

#include <cmath>
#include <vector>

namespace relicscan::bench {

unfold::Image cylinderUnroll(const cloud::PointCloud &cloud, bool bgr)
{
	const auto &pts = cloud.points;
	double rSum = 0, zMin = 1e300, zMax = -1e300;
	for (const auto &p : pts) {
		rSum += std::hypot(p.x(), p.y());
		zMin = std::min<double>(zMin, p.z());
		zMax = std::max<double>(zMax, p.z());
	}
	const double R = rSum / std::max<size_t>(pts.size(), 1), S = 2 * M_PI * R / 2048;
	unfold::Image img = unfold::makeImage(2049, static_cast<int>((zMax - zMin) / S) + 1, 3, 8, 255);
	std::vector<float> sum(static_cast<size_t>(img.width) * img.height * 4, 0.0f);
	const bool colour = cloud.hasColors();
	for (size_t k = 0; k < pts.size(); k++) {
		const double phi = std::atan2(pts[k].y(), pts[k].x());
		const int c = std::min(img.width - 1, static_cast<int>((R * phi + M_PI * R) / S));
		const int r = std::min(img.height - 1, static_cast<int>((zMax - pts[k].z()) / S));
		float *s = &sum[(static_cast<size_t>(r) * img.width + c) * 4];
		for (int ch = 0; ch < 3; ch++)
			s[ch] += colour ? cloud.colors[k][bgr ? 2 - ch : ch] : 128.0f;
		s[3] += 1.0f;
	}
	for (size_t p = 0; p < static_cast<size_t>(img.width) * img.height; p++)
		if (sum[4 * p + 3] > 0)
			for (int ch = 0; ch < 3; ch++)
				img.data[3 * p + ch] = static_cast<uint8_t>(sum[4 * p + ch] / sum[4 * p + 3]);
	return img;
}

} // namespace relicscan::bench
