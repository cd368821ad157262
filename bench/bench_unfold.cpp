/* Unfolding benchmarks on a 651,912-point decorated jar (the size of the paper's largest scan).
 *   BM_Unfold: what `relicscan unfold` does: read the PLY, unfold (rows 20 x cols 36), render all
 *     images, write all outputs.
 *   BM_Rerender: after a change of the dial (rotation) on a cached Unfolder: re-unfold and render
 *     the colour image in memory (what the web page's dial needs).
 *   Both report the process's CPU time (all threads: the main thread's alone is under half of
 *     BM_Unfold's work), which a loaded machine moves less than the wall time.
 *   BM_PngDeflate, BM_PngDeflateLibdeflate: the five images' rows deflated by relicscan's own
 *     deflate and by libdeflate's fastest level, on one core.
 *   BM_CylinderUnrollBaseline: the plain reference (cylinder_baseline.h): read the same PLY, unroll about Z
 *     (x = R phi, y = z), splat the colours and write one PNG. */
#include <chrono>
#include <cmath>
#include <ctime>
#include <cstdlib>
#include <filesystem>

#include <map>

#include <benchmark/benchmark.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <libdeflate.h>

#include "cylinder_baseline.h"
#include "png_deflate.h"
#include "relicscan/cloud/cloud_io.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/heap.h"
#include "relicscan/unfold/profile_drawing.h"
#include "relicscan/unfold/sherd_record.h"
#include "relicscan/unfold/unfold_outputs.h"
#include "synthetic_relic.h"

using namespace relicscan;
namespace fs = std::filesystem;

namespace {

constexpr size_t kPoints = 651912;

const fs::path &jarPly()
{
	static const fs::path path = [] {
		fs::path p = fs::temp_directory_path() / "relicscan-bench-jar-651912.ply";
		if (!fs::exists(p)) {
			auto relic = test::makeRelic(
				{.radius = [](double z) { return 45.0 + 12.0 * std::sin(M_PI * z / 160.0) - 0.001 * z * z; },
				 .heightMm = 160.0,
				 .points = kPoints,
				 .relief = [](double th, double z) {
					 return 0.3 * std::max(0.0, std::sin(12 * th) * std::sin(z / 6.0));
				 },
				 .noiseMm = 0.03,
				 .colour = true,
				 .colourAt = {},
				 .handleAnglesDeg = {}});
			(void)cloud::writePly(p, relic.cloud);
		}
		return p;
	}();
	return path;
}

/* The process's CPU time (all threads), ms. */
double cpuMs()
{
	timespec t{};
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
	return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

void BM_Unfold(benchmark::State &state)
{
	const fs::path in = jarPly();
	const fs::path out = fs::temp_directory_path() / "relicscan-bench-out";
	std::map<std::string, double> stageMs;
	using Clock = std::chrono::steady_clock;
	auto since = [](Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); };
	for (auto _ : state) {
		StagedDir staged;
		(void)staged.open(out);
		auto t0 = Clock::now();
		auto input = cloud::readCloud(in);
		stageMs["read"] += since(t0);
		unfold::UnfoldOptions options;
		unfold::Unfolder unfolder;
		unfolder.setCloud(std::move(input.cloud));
		double c0 = cpuMs();
		auto tr = Clock::now();
		auto result = unfolder.run(options);
		stageMs["run"] += since(tr);
		stageMs["run_cpu"] += cpuMs() - c0;
		unfold::OutputContext ctx;
		ctx.input = in.string();
		ctx.pointsIn = input.pointsInFile;
		ctx.sourceIndex = &input.sourceIndex;
		unfold::RasterResult raster;
		t0 = Clock::now();
		c0 = cpuMs();
		Status s = unfold::writeUnfoldOutputs(staged.path(), unfolder.cloud(), options, result, {}, ctx,
						      nullptr, &raster);
		stageMs["outputs"] += since(t0);
		stageMs["outputs_cpu"] += cpuMs() - c0;
		if (!s.ok() || !result.status.ok())
			state.SkipWithError("unfold failed");
		t0 = Clock::now();
		(void)staged.commit();
		stageMs["commit"] += since(t0);
		for (const auto *t : {&result.timingsMs, &raster.timingsMs})
			for (const auto &[name, ms] : *t)
				stageMs[name] += ms;
	}
	state.counters["points"] = kPoints;
	/* Where the time goes (mean ms per run; outputs = drawing, encoding and writing, which
	 * overlap: render, splat and write are its parts; run = Unfolder::run, whose stages are
	 * axis to filter_distortion). run_cpu and outputs_cpu: the process's CPU time in each (at
	 * 2 x the wall time both cores are busy). */
	for (const auto &[name, ms] : stageMs)
		state.counters[name + "_ms"] = ms / std::max<double>(1.0, static_cast<double>(state.iterations()));
}
BENCHMARK(BM_Unfold)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

void BM_Rerender(benchmark::State &state)
{
	auto input = cloud::readCloud(jarPly());
	unfold::Unfolder unfolder;
	unfolder.setCloud(std::move(input.cloud));
	unfold::UnfoldOptions options;
	(void)unfolder.run(options);
	unfold::RasterOptions ro;
	ro.relief = ro.relief16 = ro.sections = ro.distortion = false;
	int k = 0;
	std::map<std::string, double> stageMs;
	for (auto _ : state) {
		options.rotateDeg = 15.0 * (++k % 24);
		auto result = unfolder.run(options);
		auto raster = unfold::renderImages(unfolder.cloud(), result, ro);
		benchmark::DoNotOptimize(raster.unfolded.data.data());
		for (const auto *t : {&result.timingsMs, &raster.timingsMs})
			for (const auto &[name, ms] : *t)
				stageMs[name] += ms;
	}
	/* Where the time goes (mean ms per re-render). */
	for (const auto &[name, ms] : stageMs)
		state.counters[name + "_ms"] = ms / std::max<double>(1.0, static_cast<double>(state.iterations()));
}
BENCHMARK(BM_Rerender)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

void BM_CylinderUnrollBaseline(benchmark::State &state)
{
	const fs::path in = jarPly();
	const fs::path out = fs::temp_directory_path() / "relicscan-bench-cylinder.png";
	for (auto _ : state) {
		auto input = cloud::readCloud(in);
		const unfold::Image unrolled = bench::cylinderUnroll(input.cloud, /*bgr=*/true);
		const cv::Mat img(unrolled.height, unrolled.width, CV_8UC3, const_cast<uint8_t *>(unrolled.data.data()));
		std::vector<uint8_t> png;
		cv::imencode(".png", img, png);
		(void)writeFileAtomic(out, std::string_view(reinterpret_cast<const char *>(png.data()), png.size()));
	}
}
BENCHMARK(BM_CylinderUnrollBaseline)->Unit(benchmark::kMillisecond)->UseRealTime();

/* The bench jar's five images, drawn once. */
const unfold::RasterResult &jarImages()
{
	static const unfold::RasterResult images = [] {
		auto input = cloud::readCloud(jarPly());
		unfold::Unfolder unfolder;
		unfolder.setCloud(std::move(input.cloud));
		const auto result = unfolder.run({});
		return unfold::renderImages(unfolder.cloud(), result, {});
	}();
	return images;
}

std::vector<unfold::ImageView> jarImageViews()
{
	const auto &r = jarImages();
	return {r.unfolded, r.relief, r.relief16, r.sections, r.distortion};
}

/* BM_PngDeflate: the five images' rows deflated on one core by relicscan's deflate
 * (png_deflate.h); BM_PngDeflateLibdeflate: the same Sub-filtered rows by libdeflate at level 1
 * (what it replaced). Bytes out in the counters. */
void BM_PngDeflate(benchmark::State &state)
{
	const auto views = jarImageViews();
	size_t bytes = 0;
	for (auto _ : state) {
		bytes = 0;
		for (const auto &v : views)
			bytes += unfold::deflatePngRows(v).size;
	}
	state.counters["bytes_out"] = static_cast<double>(bytes);
}
BENCHMARK(BM_PngDeflate)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_PngDeflateLibdeflate(benchmark::State &state)
{
	const auto views = jarImageViews();
	std::vector<std::vector<uint8_t>> filtered;
	for (const auto &v : views) {
		const size_t bpp = static_cast<size_t>(v.channels) * v.bits / 8, rowBytes = v.width * bpp;
		std::vector<uint8_t> f;
		for (int y = 0; y < v.height; y++) {
			const uint8_t *row = v.data + y * rowBytes;
			f.push_back(1);
			for (size_t i = 0; i < rowBytes; i++) {
				const size_t be = v.bits == 16 ? i ^ 1 : i;
				f.push_back(static_cast<uint8_t>(row[be] - (i >= bpp ? row[be - bpp] : 0)));
			}
		}
		filtered.push_back(std::move(f));
	}
	libdeflate_compressor *c = libdeflate_alloc_compressor(1);
	std::vector<uint8_t> out;
	size_t bytes = 0;
	for (auto _ : state) {
		bytes = 0;
		for (const auto &f : filtered) {
			out.resize(libdeflate_zlib_compress_bound(c, f.size()));
			bytes += libdeflate_zlib_compress(c, f.data(), f.size(), out.data(), out.size());
		}
	}
	libdeflate_free_compressor(c);
	state.counters["bytes_out"] = static_cast<double>(bytes);
}
BENCHMARK(BM_PngDeflateLibdeflate)->Unit(benchmark::kMillisecond)->UseRealTime();

/* What a whole vessel's unfolding does since fd8c425 that it did not then (issue 23's speed), on
 * the bench jar, each part on its own (docs/performance.md):
 *   BM_WholeAxis: the axis stage's estimation as prepareAxis runs it: estimateAxis with the
 *     whole vessel's coverage and meridional-normal checks, then orientAxis (which way up);
 *     counters: checks_ms, what the checks add to the estimation alone, and orient_ms.
 *   BM_WholeProfile: the pottery record and drawing that writeUnfoldOutputs makes of a whole
 *     vessel (recordSherd from 15,000 of its meridian band's points, drawProfile, profile.png's
 *     deflate); counters: record_ms, drawing_ms, png_ms.
 * The counters are the process's CPU time (a loaded machine stretches the wall time). */

void BM_WholeAxis(benchmark::State &state)
{
	const auto input = cloud::readCloud(jarPly());
	const auto &points = input.cloud.points;
	double checksMs = 0.0, orientMs = 0.0;
	for (auto _ : state) {
		double t0 = cpuMs();
		(void)unfold::estimateAxis(points, {});
		const double alone = cpuMs() - t0;
		t0 = cpuMs();
		unfold::AxisResult axis = unfold::estimateAxis(points, {}, input.cloud.normals);
		checksMs += (cpuMs() - t0) - alone;
		t0 = cpuMs();
		benchmark::DoNotOptimize(unfold::orientAxis(points, axis, false));
		orientMs += cpuMs() - t0;
	}
	const double n = std::max<double>(1.0, static_cast<double>(state.iterations()));
	state.counters["checks_ms"] = checksMs / n;
	state.counters["orient_ms"] = orientMs / n;
}
BENCHMARK(BM_WholeAxis)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

void BM_WholeProfile(benchmark::State &state)
{
	auto input = cloud::readCloud(jarPly());
	unfold::Unfolder unfolder;
	unfolder.setCloud(std::move(input.cloud));
	const unfold::UnfoldResult r = unfolder.run({});
	const cloud::PointCloud &cloud = unfolder.cloud();
	unfold::RecordOptions ro;
	ro.maxPoints = 15000; // a whole vessel's, as writeUnfoldOutputs sets it
	double recordMs = 0.0, drawingMs = 0.0, pngMs = 0.0;
	for (auto _ : state) {
		double t0 = cpuMs();
		const unfold::SherdRecord rec =
			unfold::recordSherd(cloud, r.axis, nullptr, r.part.size() == cloud.size() ? &r.part : nullptr, ro);
		recordMs += cpuMs() - t0;
		if (!rec.status.ok()) {
			state.SkipWithError("no record");
			break;
		}
		t0 = cpuMs();
		const unfold::ProfileDrawing drawing = unfold::drawProfile(rec);
		drawingMs += cpuMs() - t0;
		t0 = cpuMs();
		benchmark::DoNotOptimize(unfold::deflatePngRows(drawing.png).size);
		pngMs += cpuMs() - t0;
	}
	const double n = std::max<double>(1.0, static_cast<double>(state.iterations()));
	state.counters["record_ms"] = recordMs / n;
	state.counters["drawing_ms"] = drawingMs / n;
	state.counters["png_ms"] = pngMs / n;
}
BENCHMARK(BM_WholeProfile)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

} // namespace

/* The program's main: the heap set up as relicscan's own main does. */
int main(int argc, char **argv)
{
	relicscan::tuneHeapForLargeBuffers();
	/* RELICSCAN_BENCH_THREADS=1: every parallel loop on the calling thread, so that callgrind's
	 * counts of a function (--toggle-collect) hold all of its work, for comparing two builds
	 * instruction by instruction (their times move by 5 % on this VM). */
	if (const char *t = std::getenv("RELICSCAN_BENCH_THREADS"); t && std::atoi(t) > 0)
		cv::setNumThreads(std::atoi(t));
	benchmark::Initialize(&argc, argv);
	if (benchmark::ReportUnrecognizedArguments(argc, argv))
		return 1;
	benchmark::RunSpecifiedBenchmarks();
	benchmark::Shutdown();
	return 0;
}
