/* relicscan demo: a built-in decorated jar, unfolded into a folder: the main job until the
 * virtual scan rig lands. */
#include <cmath>
#include <cstdio>

#include <nlohmann/json.hpp>

#include "relicscan/cloud/cloud_io.h"
#include "relicscan/cloud/synthetic_relic.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/station/cli_common.h"
#include "relicscan/station/commands.h"
#include "relicscan/unfold/unfold_outputs.h"

namespace relicscan::station {

namespace {

/* A jar 160 mm high with incised bands, a zig-zag frieze in relief and a painted band. */
cloud::RelicSpec demoJar(size_t points)
{
	cloud::RelicSpec spec;
	spec.radius = [](double z) { return 45.0 + 12.0 * std::sin(M_PI * z / 160.0) - 4.0 * std::exp(-std::pow((z - 150.0) / 8.0, 2)); };
	spec.heightMm = 160.0;
	spec.points = points;
	spec.noiseMm = 0.02;
	spec.relief = [](double th, double z) {
		double v = 0.0;
		for (double zc : {40.0, 46.0, 120.0}) // incised bands
			v -= 0.35 * std::exp(-std::pow((z - zc) / 0.8, 2));
		/* Zig-zag frieze between z = 70 and 100: a raised ridge. */
		const double phase = std::fmod(th / (2 * M_PI) * 18.0 + 18.0, 1.0);
		const double zz = 70.0 + 30.0 * (phase < 0.5 ? 2 * phase : 2 - 2 * phase);
		v += 0.45 * std::exp(-std::pow((z - zz) / 1.2, 2));
		return v;
	};
	spec.colour = true;
	spec.colourAt = [](double th, double z) -> cloud::Rgb {
		const bool band = z > 55.0 && z < 62.0;
		const bool dots = z > 104.0 && z < 112.0 && std::fmod(th / (2 * M_PI) * 36.0 + 36.0, 1.0) < 0.4;
		if (band || dots)
			return {60, 40, 30};
		const double shade = 0.92 + 0.08 * std::sin(z / 9.0);
		return {static_cast<uint8_t>(196 * shade), static_cast<uint8_t>(120 * shade),
			static_cast<uint8_t>(84 * shade)};
	};
	return spec;
}

} // namespace

void addDemoCommand(CLI::App &app, int &exitCode)
{
	auto out = std::make_shared<std::string>("out");
	auto points = std::make_shared<size_t>(400000);
	auto quiet = std::make_shared<bool>(false);
	CLI::App *cmd = app.add_subcommand("demo", kDemoSummary);
	cmd->add_option("-o,--out", *out, "output folder")->capture_default_str();
	cmd->add_option("--points", *points, "points of the jar")->capture_default_str()->check(CLI::Range(1000, 5000000));
	cmd->add_flag("--quiet", *quiet, "no progress");
	cmd->callback([=, &exitCode] {
		Progress progress(*quiet);
		StagedDir staged;
		if (Status s = staged.open(*out); !s.ok()) {
			exitCode = reportError(s);
			return;
		}
		progress.stage("making the jar");
		auto jar = cloud::makeRelic(demoJar(*points));
		if (Status s = cloud::writePly(staged.file("relic.ply"), jar.cloud); !s.ok()) {
			exitCode = reportError(s);
			return;
		}
		unfold::UnfoldOptions options;
		options.axis.mode = unfold::AxisMode::Auto;
		/* Fine sections: the flat patches' sag across a 10 degree column (0.2 mm on this jar)
		 * would stand out beside decoration a few tenths of a millimetre deep. */
		options.rows = 40;
		options.cols = 120;
		options.progress = [&](const char *stage) { progress.stage(stage); };
		if (Status s = unfold::unfoldToFolder(jar.cloud, {}, options, staged.path(), nullptr, {}, "relic.ply");
		    !s.ok()) {
			exitCode = reportError(s);
			return;
		}
		if (Status s = staged.commit(); !s.ok()) {
			exitCode = reportError(s);
			return;
		}
		progress.done();
		std::printf("unfolded a %zu-point decorated jar into %s/:\n", jar.cloud.size(), out->c_str());
		for (const char *f : {"unfolded.png", "relief.png", "relief16.png", "sections.png", "distortion.png",
				      "developed.ply", "metadata.json", "relic.ply"})
			std::printf("  %s/%s\n", out->c_str(), f);
		exitCode = 0;
	});
}

} // namespace relicscan::station
