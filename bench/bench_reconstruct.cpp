/* One view of the built-in jar (1280 x 960) from its frames to the merge's voxel grid, as a scan's
 * worker does it after the view's last frame: decode, triangulate, turntable frame and crop, voxels,
 * outlier removal, fold. The stages are benchmarks of their own, so the part of the time after a
 * scan's last frame that each takes can be read off (docs/performance.md). */
#include <benchmark/benchmark.h>

#include <opencv2/core/utility.hpp>

#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/decode.h"
#include "relicscan/sl/merge_views.h"
#include "relicscan/sl/triangulate.h"

using namespace relicscan;

namespace {

struct View {
	sim::SceneConfig scene;
	sl::PatternSet set;
	sl::Calibration calibration;
	std::vector<sl::Image> frames;
	sl::Image colour;
	sl::DecodeOptions decode;
	sl::MergeOptions crop;
	double turntableRad = 0.3;
};

const View &view()
{
	static const View v = [] {
		View v;
		v.scene = sim::defaultScene();
		const sim::VirtualRig rig(v.scene);
		const sim::ViewGeometry g = rig.computeView(v.turntableRad);
		v.set = sl::makePatternSet(sim::rigPatternOptions(v.scene.rig, true, 4)).set;
		v.frames = sim::captureSequence(rig, g, v.set, 1);
		v.colour = v.frames[v.set.indexOf(sl::FrameKind::White)];
		v.calibration = rig.trueCalibration();
		v.decode.gamma = 1.0 / v.scene.rig.cameraGamma;
		return v;
	}();
	return v;
}

std::vector<const sl::Image *> framePointers(const View &v)
{
	std::vector<const sl::Image *> p;
	for (const sl::Image &f : v.frames)
		p.push_back(&f);
	return p;
}

const sl::DecodeResult &decoded()
{
	static const sl::DecodeResult d = [] {
		sl::DecodeResult d;
		sl::decodeInto(view().set, framePointers(view()), view().decode, d);
		return d;
	}();
	return d;
}

const cloud::PointCloud &cameraPoints()
{
	static const cloud::PointCloud c = sl::Triangulator(view().calibration).triangulate(decoded(), &view().colour).cloud;
	return c;
}

const cloud::PointCloud &voxels()
{
	static const cloud::PointCloud c = sl::voxelDownsample(
		sl::cropToRelic(sl::toTurntableFrame(cameraPoints(), view().calibration, view().turntableRad), view().crop),
		view().crop.voxelMm);
	return c;
}

void BM_ViewDecode(benchmark::State &state)
{
	const View &v = view();
	const auto frames = framePointers(v);
	sl::DecodeResult r;
	for (auto _ : state) {
		sl::decodeInto(v.set, frames, v.decode, r);
		benchmark::DoNotOptimize(r.validCount);
	}
}
BENCHMARK(BM_ViewDecode)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_ViewTriangulate(benchmark::State &state)
{
	const sl::Triangulator t(view().calibration);
	for (auto _ : state) {
		sl::TriangulateResult r = t.triangulate(decoded(), &view().colour);
		benchmark::DoNotOptimize(r.cloud.size());
	}
	state.counters["points"] = double(cameraPoints().size());
}
BENCHMARK(BM_ViewTriangulate)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_ViewCropVoxels(benchmark::State &state)
{
	const View &v = view();
	for (auto _ : state) {
		cloud::PointCloud c = sl::voxelDownsample(
			sl::cropToRelic(sl::toTurntableFrame(cameraPoints(), v.calibration, v.turntableRad), v.crop), v.crop.voxelMm);
		benchmark::DoNotOptimize(c.size());
	}
	state.counters["points"] = double(voxels().size());
}
BENCHMARK(BM_ViewCropVoxels)->Unit(benchmark::kMillisecond)->UseRealTime();

/* Arg: OpenCV's worker threads (the neighbour searches are spread over them). */
void BM_ViewOutliers(benchmark::State &state)
{
	const int before = cv::getNumThreads();
	cv::setNumThreads(static_cast<int>(state.range(0)));
	for (auto _ : state) {
		cloud::PointCloud c = sl::removeOutliers(voxels(), view().crop);
		benchmark::DoNotOptimize(c.size());
	}
	cv::setNumThreads(before);
}
BENCHMARK(BM_ViewOutliers)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_ViewFold(benchmark::State &state)
{
	const cloud::PointCloud kept = sl::removeOutliers(voxels(), view().crop);
	for (auto _ : state) {
		sl::VoxelMerger merger(view().crop.voxelMm);
		merger.add(kept, view().crop);
		benchmark::DoNotOptimize(merger.inputPoints());
	}
}
BENCHMARK(BM_ViewFold)->Unit(benchmark::kMillisecond)->UseRealTime();

} // namespace
