#include "distortion.h"

#include <algorithm>
#include <cmath>

namespace relicscan::unfold
{

DistortionResult measureDistortion(const std::vector<Patch> &patches, const GridDevelopment &grid,
    const PeerDevelopment &peers, int rows, int cols)
{
	DistortionResult out;
	const size_t cells = static_cast<size_t>(rows) * cols,
		     stride = static_cast<size_t>(cols) + 1;
	if (rows < 1 || cols < 1 || patches.size() != cells
	    || grid.right.size() != (rows + 1) * stride || grid.left.size() != grid.right.size())
		return out;
	constexpr double kTwoPi = 2.0 * M_PI;
	out.cells.resize(cells);
	double sumRow = 0, sumMer = 0;
	DistortionSummary &ds = out.summary;
	ds.rowMax = ds.meridianMax = 0.0;
	const int seam = grid.seam;
	for (int i = 0; i < rows; i++)
		for (int j = 0; j < cols; j++) {
			const Patch &patch = patches[static_cast<size_t>(i) * cols + j];
			const std::vector<Eigen::Vector2d> &dev = j < seam ? grid.right : grid.left;
			auto dAt = [&](double u, double v) -> Eigen::Vector2d {
				if (peers.method == Method::Paper)
					return (1 - u) * (1 - v) * dev[(i + 1) * stride + j]
					    + u * (1 - v) * dev[(i + 1) * stride + j + 1]
					    + (1 - u) * v * dev[i * stride + j]
					    + u * v * dev[i * stride + j + 1];
				float dd;
				const double phi
				    = kTwoPi * (j + u) / cols - (j < seam ? 0.0 : kTwoPi);
				return peers.develop(patch.at(u, v), phi, dd);
			};
			const double row3 = (patch.at(1, 0.5) - patch.at(0, 0.5)).norm();
			const double mer3 = (patch.at(0.5, 1) - patch.at(0.5, 0)).norm();
			const double rowD = (dAt(1, 0.5) - dAt(0, 0.5)).norm();
			const double merD = (dAt(0.5, 1) - dAt(0.5, 0)).norm();
			CellDistortion &cd = out.cells[static_cast<size_t>(i) * cols + j];
			cd.rowStretch = static_cast<float>(row3 > 1e-12 ? rowD / row3 : 1.0);
			cd.meridianStretch = static_cast<float>(mer3 > 1e-12 ? merD / mer3 : 1.0);
			ds.rowMax = std::max(ds.rowMax, static_cast<double>(cd.rowStretch));
			ds.meridianMax
			    = std::max(ds.meridianMax, static_cast<double>(cd.meridianStretch));
			sumRow += (cd.rowStretch - 1.0) * (cd.rowStretch - 1.0);
			sumMer += (cd.meridianStretch - 1.0) * (cd.meridianStretch - 1.0);
		}
	ds.rowRms = std::sqrt(sumRow / (rows * cols));
	ds.meridianRms = std::sqrt(sumMer / (rows * cols));
	return out;
}

} // namespace relicscan::unfold
