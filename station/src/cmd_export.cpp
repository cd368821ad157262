/* relicscan export --bagit: stored scans as BagIt 1.0 packages (RFC 8493) for an archive. */
#include <algorithm>
#include <cstdio>

#include "bagit.h"
#include "relicscan/station/cli_common.h"
#include "relicscan/station/commands.h"

namespace relicscan::station
{

namespace fs = std::filesystem;

namespace
{

struct ExportArgs {
	bool bagit = false, quiet = false;
	std::vector<std::string> paths;
	std::string out, organization;
};

/* A scan folder holds manifest.json; a folder of scans (the state dir's scans/) holds them. */
std::vector<fs::path> scanFolders(const fs::path &p)
{
	std::vector<fs::path> out;
	std::error_code ec;
	if (fs::is_regular_file(p / "manifest.json", ec)) {
		out.push_back(p);
		return out;
	}
	for (const auto &e : fs::directory_iterator(p, ec))
		if (e.is_directory() && fs::is_regular_file(e.path() / "manifest.json", ec))
			out.push_back(e.path());
	std::sort(out.begin(), out.end());
	return out;
}

} // namespace

void addExportCommand(CLI::App &app, int &exitCode)
{
	auto args = std::make_shared<ExportArgs>();
	CLI::App *cmd = app.add_subcommand("export", kExportSummary);
	cmd->add_flag(
	    "--bagit", args->bagit, "as BagIt 1.0 packages (RFC 8493), one folder a scan");
	cmd->add_option(
	       "paths", args->paths, "scan folders, or folders of scans (the state dir's scans/)")
	    ->required();
	cmd->add_option("-o,--out", args->out, "folder that receives <scan-id>/ bags")->required();
	cmd->add_option("--organization", args->organization, "bag-info.txt's Source-Organization");
	cmd->add_flag("-q,--quiet", args->quiet, "no listing");
	cmd->callback([args, &exitCode] {
		if (!args->bagit) {
			exitCode = reportError(
			    {StatusCode::InvalidArgument, "export needs a format: --bagit"});
			return;
		}
		std::vector<fs::path> scans;
		for (const std::string &p : args->paths) {
			const std::vector<fs::path> found = scanFolders(p);
			if (found.empty()) {
				exitCode = reportError({StatusCode::NotFound,
				    p + ": no scan (no manifest.json) in it or below it"});
				return;
			}
			scans.insert(scans.end(), found.begin(), found.end());
		}
		std::error_code ec;
		fs::create_directories(args->out, ec);
		const std::string date = baggingDateToday();
		for (const fs::path &scan : scans) {
			const fs::path target = fs::path(args->out) / scan.filename();
			if (fs::exists(target, ec)) {
				exitCode = reportError({StatusCode::InvalidArgument,
				    target.string() + " exists already"});
				return;
			}
			const BagPlan plan
			    = planBag(scan, scanBagInfo(scan, args->organization), date);
			Status s = writeBagFolder(plan, scan, target);
			if (s.ok())
				s = validateBag(target);
			if (!s.ok()) {
				exitCode = reportError(
				    {s.code(), scan.filename().string() + ": " + s.message()});
				return;
			}
			if (!args->quiet)
				std::printf(
				    "%s (%zu files)\n", target.c_str(), plan.payload.size());
		}
		exitCode = 0;
	});
}

} // namespace relicscan::station
