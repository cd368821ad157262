/* Decoding one view: relicscan's whole-image decoder against OpenCV's per-pixel
 * GrayCodePattern::getProjPixel, on the same rendered 1280 x 960 frames of the default rig.
 * Both report seconds per camera pixel ("s_per_px"). */
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>
#include <opencv2/structured_light.hpp>

#include "relicscan/sim/virtual_rig.h"
#include "relicscan/sl/decode.h"

using namespace relicscan;

namespace {

struct Capture {
	sl::PatternSet set;
	std::vector<sl::Image> frames;
	sl::DecodeOptions options;
	std::vector<cv::Mat> grayFrames; // OpenCV's order: column pairs, then row pairs
	int width = 0, height = 0;
};

const Capture &capture()
{
	static const Capture c = [] {
		Capture c;
		const sim::SceneConfig scene = sim::defaultScene();
		const sim::VirtualRig rig(scene);
		const sim::ViewGeometry view = rig.computeView(0.0);
		c.set = sl::makePatternSet(sim::rigPatternOptions(scene.rig, true, 4)).set;
		c.frames = sim::captureSequence(rig, view, c.set, 1);
		c.options.gamma = 1.0 / scene.rig.cameraGamma;
		c.width = view.width;
		c.height = view.height;
		for (sl::FrameKind kind : {sl::FrameKind::ColumnBit, sl::FrameKind::RowBit}) {
			const int bits = kind == sl::FrameKind::ColumnBit ? c.set.columnBits() : c.set.rowBits();
			for (int k = 0; k < bits; ++k)
				for (bool inv : {false, true}) {
					const sl::Image &f = c.frames[c.set.indexOf(kind, k, inv)];
					c.grayFrames.emplace_back(f.height, f.width, CV_8U, const_cast<uint8_t *>(f.data.data()));
				}
		}
		return c;
	}();
	return c;
}

void setPerPixel(benchmark::State &state, double pixels)
{
	state.counters["s_per_px"] = benchmark::Counter(pixels, benchmark::Counter::kIsIterationInvariantRate |
									 benchmark::Counter::kInvert);
}

void BM_Decode(benchmark::State &state)
{
	const Capture &c = capture();
	std::vector<const sl::Image *> frames;
	for (const sl::Image &f : c.frames)
		frames.push_back(&f);
	sl::DecodeResult r; /* reused from view to view, as a scan does */
	for (auto _ : state) {
		sl::decodeInto(c.set, frames, c.options, r);
		benchmark::DoNotOptimize(r.validCount);
	}
	setPerPixel(state, double(c.width) * c.height);
}
BENCHMARK(BM_Decode)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_OpenCvGetProjPixel(benchmark::State &state)
{
	const Capture &c = capture();
	cv::structured_light::GrayCodePattern::Params params;
	params.width = c.set.projectorWidth();
	params.height = c.set.projectorHeight();
	cv::Ptr<cv::structured_light::GrayCodePattern> gray = cv::structured_light::GrayCodePattern::create(params);
	for (auto _ : state) {
		size_t found = 0;
		cv::Point p;
		for (int y = 0; y < c.height; ++y)
			for (int x = 0; x < c.width; ++x)
				found += !gray->getProjPixel(c.grayFrames, x, y, p);
		benchmark::DoNotOptimize(found);
	}
	setPerPixel(state, double(c.width) * c.height);
}
BENCHMARK(BM_OpenCvGetProjPixel)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);

} // namespace
