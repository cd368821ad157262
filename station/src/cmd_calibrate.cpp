/* relicscan calibrate: a camera-projector(-turntable) calibration into one YAML file, from real
 * captures (procam-kamino410's layout) or through rendered boards on the virtual rig. */
#include <algorithm>
#include <charconv>
#include <cstdio>
#include <system_error>

#include <nlohmann/json.hpp>

#include "relicscan/sl/decode.h"
#include "relicscan/sl/image_io.h"
#include "relicscan/sl/procam_calibration.h"
#include "relicscan/station/cli_common.h"
#include "relicscan/station/commands.h"
#include "scan_job.h"

namespace relicscan::station {

namespace fs = std::filesystem;

namespace {

struct CalibrateArgs {
	std::string procam, board = "9x7", projector, scene, output;
	double square = 0.0, liftMm = 0.0;
	int minContrast = 20;
	bool sim = false, quiet = false;
};

/* "AxB": two whole numbers (digits only) and an x between. A number too large for an int is
 * refused with the same message (std::stoi threw on it). */
Status parseSize(const std::string &s, const char *what, int &a, int &b)
{
	const Status bad = {StatusCode::InvalidArgument, std::string(what) + " expects AxB (e.g. 9x7), got '" + s + "'"};
	auto number = [](const char *begin, const char *end, int &out) {
		if (begin == end || *begin < '0' || *begin > '9')
			return false;
		const auto [at, ec] = std::from_chars(begin, end, out);
		return ec == std::errc() && at == end;
	};
	const size_t x = s.find('x');
	if (x == std::string::npos)
		return bad;
	const char *const p = s.data();
	if (!number(p, p + x, a) || !number(p + x + 1, p + s.size(), b))
		return bad;
	return {};
}

Status calibrateReal(const CalibrateArgs &args, Progress &progress)
{
	sl::BoardSpec board;
	if (Status st = parseSize(args.board, "--board", board.cols, board.rows); !st.ok())
		return st;
	if (board.cols < 3 || board.rows < 3)
		return {StatusCode::InvalidArgument, "--board needs at least 3x3 inner corners"};
	if (!(args.square > 0))
		return {StatusCode::InvalidArgument, "--square must be > 0 (the square's size, mm)"};
	board.squareMm = args.square;
	board.liftMm = args.liftMm;
	int pw = 0, ph = 0;
	if (Status st = parseSize(args.projector, "--projector", pw, ph); !st.ok())
		return st;
	auto ps = sl::makePatternSet({.projectorWidth = pw, .projectorHeight = ph, .layout = sl::PatternLayout::OpenCvGrayCode});
	if (!ps.status.ok())
		return ps.status;
	const fs::path dir = args.procam;
	if (!fs::is_directory(dir))
		return {StatusCode::NotFound, "--procam " + dir.string() + " is not a folder"};
	std::vector<fs::path> captures;
	for (const auto &e : fs::directory_iterator(dir))
		if (e.is_directory() && e.path().filename().string().rfind("capture_", 0) == 0)
			captures.push_back(e.path());
	std::sort(captures.begin(), captures.end());
	if (captures.size() < 3)
		return {StatusCode::BadInput, dir.string() + " has " + std::to_string(captures.size()) +
						      " capture_* folders, 3 or more needed"};
	sl::DecodeOptions dopt;
	dopt.minContrast = args.minContrast;
	std::vector<sl::BoardObservation> obs;
	int camW = 0, camH = 0;
	for (size_t c = 0; c < captures.size(); ++c) {
		progress.stage("pose " + std::to_string(c + 1) + "/" + std::to_string(captures.size()));
		std::vector<sl::Image> frames;
		for (int i = 0; i < ps.set.frameCount(); ++i) {
			char name[32];
			std::snprintf(name, sizeof name, "graycode_%02d.png", i);
			sl::PngReadResult img = sl::readPng(captures[c] / name, 1);
			if (!img.status.ok())
				return img.status;
			frames.push_back(std::move(img.image));
		}
		const sl::DecodeResult d = sl::decode(ps.set, frames, dopt);
		if (!d.status.ok())
			return d.status;
		camW = d.width;
		camH = d.height;
		obs.push_back(sl::observeBoard(frames[ps.set.indexOf(sl::FrameKind::White)], d, board));
		if (obs.back().corners.empty())
			std::fprintf(stderr, "relicscan: no %dx%d board found in %s (pose skipped)\n", board.cols, board.rows,
				     captures[c].string().c_str());
	}
	progress.stage("calibrating");
	const auto r = sl::calibrateProcam(obs, board, camW, camH, pw, ph);
	if (!r.status.ok())
		return r.status;
	if (Status st = sl::writeCalibration(args.output, r.calibration); !st.ok())
		return st;
	progress.done();
	const auto &c = r.calibration;
	std::printf("calibrated from %zu poses: camera f %.1f/%.1f px rms %.3f px; projector f %.1f/%.1f px rms %.3f "
		    "px; stereo rms %.3f px -> %s\n",
		    r.posesUsed, c.camera.fx, c.camera.fy, c.rmsCamera, c.projector.fx, c.projector.fy, c.rmsProjector,
		    c.rmsStereo, args.output.c_str());
	return {};
}

Status calibrateSim(const CalibrateArgs &args, Progress &progress)
{
	SimCalibrateOptions o;
	o.scene = args.scene;
	o.output = args.output;
	o.progress = [&](const std::string &stage, int done, int total) {
		progress.stage(stage + " " + std::to_string(done) + "/" + std::to_string(total));
	};
	SimCalibrateResult r = runSimCalibrate(o);
	if (!r.status.ok())
		return r.status;
	progress.done();
	std::printf("calibrated on the virtual rig from %d poses: camera rms %.3f px, projector rms %.3f px, stereo "
		    "rms %.3f px, axis fit %.4f mm -> %s\n",
		    r.summary["poses"].get<int>(), r.summary["rms_camera"].get<double>(),
		    r.summary["rms_projector"].get<double>(), r.summary["rms_stereo"].get<double>(),
		    r.summary["axis_fit_rms_mm"].get<double>(), args.output.c_str());
	return {};
}

} // namespace

void addCalibrateCommand(CLI::App &app, int &exitCode)
{
	auto args = std::make_shared<CalibrateArgs>();
	CLI::App *cmd = app.add_subcommand("calibrate", kCalibrateSummary);
	cmd->add_option("--procam", args->procam, "folder of capture_*/graycode_*.png (OpenCV GrayCodePattern layout)");
	cmd->add_flag("--sim", args->sim, "calibrate the virtual rig through rendered boards (with the turntable axis)");
	cmd->add_option("--scene", args->scene, "virtual rig scene file (TOML), with --sim");
	cmd->add_option("--board", args->board, "inner corners COLSxROWS")->capture_default_str();
	cmd->add_option("--square", args->square, "square size (mm)");
	cmd->add_option("--lift", args->liftMm, "height of the lowest corner row above the turntable plate (mm)");
	cmd->add_option("--projector", args->projector, "projector size WxH");
	cmd->add_option("--min-contrast", args->minContrast, "white - black below this is shadow (DN)")->capture_default_str();
	cmd->add_option("-o,--output", args->output, "calibration file to write (YAML)")->required();
	cmd->add_flag("-q,--quiet", args->quiet, "no progress");
	cmd->callback([args, &exitCode] {
		Progress progress(args->quiet);
		Status st;
		if (args->sim == !args->procam.empty())
			st = {StatusCode::InvalidArgument, "calibrate needs exactly one of --procam DIR and --sim"};
		else if (args->sim)
			st = calibrateSim(*args, progress);
		else if (args->projector.empty() || args->square <= 0)
			st = {StatusCode::InvalidArgument, "calibrate --procam needs --board, --square and --projector"};
		else
			st = calibrateReal(*args, progress);
		progress.done();
		exitCode = st.ok() ? 0 : reportError(st);
	});
}

} // namespace relicscan::station
