/* The fragment's axis (issue 19): a 150,000-point sherd of a jar, both faces and its breaks,
 * tilted, no normals given (they are estimated), through estimateSherdAxis. */
#include <algorithm>
#include <cmath>
#include <map>
#include <string>

#include <benchmark/benchmark.h>

#include "relicscan/cloud/synthetic_sherd.h"
#include "relicscan/unfold/sherd_axis.h"
#include "relicscan/unfold/unfold.h"
#include "sherd_cases.h"

using namespace relicscan;

namespace
{

/* 80 deg x 60 mm of a jar's wall, both faces 6 mm apart and its breaks, 150,000 points, tilted,
 * no normals given (they are estimated). */
cloud::SherdSpec benchSherd()
{
	cloud::SherdSpec spec = relicscan::test::jarWallSherd(1);
	spec.points = 150000;
	spec.normals = false;
	spec.offsetMm = Eigen::Vector3d::Zero();
	return spec;
}

} // namespace

static void BM_SherdAxis(benchmark::State &state)
{
	cloud::SherdSpec spec = benchSherd();
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	for (auto _ : state) {
		const unfold::SherdAxisResult r = unfold::estimateSherdAxis(s.cloud.points, {});
		if (!r.status.ok())
			state.SkipWithError(r.status.message().c_str());
		benchmark::DoNotOptimize(r.direction);
	}
}
BENCHMARK(BM_SherdAxis)->Unit(benchmark::kMillisecond)->UseRealTime();

/* The whole unfolding of that sherd (issue 19's BM_Sherd: at most 0.5 s on 2 cores): the axis
 * from its shape, its faces, the exterior's and the interior's developments, the images. */
static void BM_Sherd(benchmark::State &state)
{
	cloud::SherdSpec spec = benchSherd();
	spec.relief
	    = [](double th, double z) { return 0.3 * std::sin(th * 30.0) * std::cos(z / 5.0); };
	const cloud::SyntheticSherd s = cloud::makeSherd(spec);
	unfold::UnfoldOptions o;
	o.axis.mode = unfold::AxisMode::Auto;
	std::map<std::string, double> stageMs;
	for (auto _ : state) {
		const unfold::UnfoldResult r = unfold::unfoldCloud(s.cloud, o);
		if (!r.status.ok())
			state.SkipWithError(r.status.message().c_str());
		benchmark::DoNotOptimize(r.pointsKept);
		state.counters["fragment"] = r.axis.fragment;
		state.counters["sd_deg"] = r.axis.sdDeg;
		state.counters["kept"] = static_cast<double>(r.pointsKept);
		for (const auto &[name, ms] : r.timingsMs)
			stageMs[name] += ms;
	}
	/* Where the time goes (mean wall ms per run of the unfolding's own stages). */
	for (const auto &[name, ms] : stageMs)
		state.counters[name + "_ms"] = ms / std::max<double>(1.0, static_cast<double>(state.iterations()));
}
BENCHMARK(BM_Sherd)->Unit(benchmark::kMillisecond)->UseRealTime();
