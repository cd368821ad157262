/* relicscan export --bagit: stored scans as BagIt 1.0 packages (RFC 8493) for an archive. */
#include <algorithm>
#include <cstdio>
#include <ctime>
#include <fstream>

#include <nlohmann/json.hpp>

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

std::string todayUtc()
{
	const std::time_t now = std::time(nullptr);
	std::tm tm {};
	gmtime_r(&now, &tm);
	char buf[16];
	std::strftime(buf, sizeof(buf), "%Y-%m-%d", &tm);
	return buf;
}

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

/* bag-info.txt's labels from the scan's manifest: its id, when it was started, the station's
 * organisation, and the find's record when the scan carries one ("find": {label: value}). */
BagInfo bagInfoOf(const fs::path &scan, const std::string &organization)
{
	BagInfo info;
	if (!organization.empty())
		info.emplace_back("Source-Organization", organization);
	info.emplace_back("External-Identifier", scan.filename().string());
	std::ifstream in(scan / "manifest.json");
	const nlohmann::json m = nlohmann::json::parse(in, nullptr, false);
	if (m.is_object()) {
		if (m.contains("started") && m["started"].is_string())
			info.emplace_back("Scan-Date", m["started"].get<std::string>());
		if (m.contains("find") && m["find"].is_object())
			for (const auto &[k, v] : m["find"].items())
				if (v.is_string())
					info.emplace_back("Find-" + k, v.get<std::string>());
	}
	return info;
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
		const std::string date = todayUtc();
		for (const fs::path &scan : scans) {
			const fs::path target = fs::path(args->out) / scan.filename();
			if (fs::exists(target, ec)) {
				exitCode = reportError({StatusCode::InvalidArgument,
				    target.string() + " exists already"});
				return;
			}
			const BagPlan plan
			    = planBag(scan, bagInfoOf(scan, args->organization), date);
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
