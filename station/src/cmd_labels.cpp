/* relicscan labels: a printable sheet of find labels (SVG, A4), each a QR code the station reads
 * when the label is held up to its camera (docs/archive.md, "The find's label"). */
#include <cstdio>
#include <fstream>
#include <sstream>

#include "find_record.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/station/cli_common.h"
#include "relicscan/station/commands.h"

namespace relicscan::station
{

namespace fs = std::filesystem;

namespace
{

struct LabelsArgs {
	std::string site, trench, context, material, prefix, csv, out;
	int first = 1, count = 0;
};

/* One CSV field list of a line (no quotes: label values hold no comma). */
std::vector<std::string> splitCsv(const std::string &line)
{
	std::vector<std::string> out;
	std::string cur;
	for (char c : line) {
		if (c == ',') {
			out.push_back(cur);
			cur.clear();
		} else if (c != '\r')
			cur += c;
	}
	out.push_back(cur);
	return out;
}

Status readCsv(const std::string &path, std::vector<FindRecord> &out)
{
	std::ifstream in(path);
	if (!in)
		return {StatusCode::NotFound, path + ": cannot be read"};
	std::string line;
	if (!std::getline(in, line))
		return {StatusCode::BadInput, path + ": empty (the first line names the columns)"};
	const std::vector<std::string> header = splitCsv(line);
	for (const std::string &h : header)
		if (!isLabelField(h))
			return {StatusCode::BadInput,
			    path + ": unknown column \"" + h
				+ "\" (site, trench, context, find, material)"};
	for (int n = 2; std::getline(in, line); ++n) {
		if (line.empty() || line == "\r")
			continue;
		const std::vector<std::string> v = splitCsv(line);
		if (v.size() != header.size())
			return {StatusCode::BadInput,
			    path + " line " + std::to_string(n) + ": " + std::to_string(v.size())
				+ " fields, the header has " + std::to_string(header.size())};
		FindRecord r;
		for (size_t k = 0; k < v.size(); ++k)
			if (!v[k].empty())
				r[header[k]] = v[k];
		out.push_back(std::move(r));
	}
	return {};
}

} // namespace

void addLabelsCommand(CLI::App &app, int &exitCode)
{
	auto a = std::make_shared<LabelsArgs>();
	CLI::App *cmd = app.add_subcommand("labels", kLabelsSummary);
	cmd->add_option("--site", a->site, "the site on every label");
	cmd->add_option("--trench", a->trench, "the trench or area");
	cmd->add_option("--context", a->context, "the context");
	cmd->add_option("--material", a->material, "the material (optional)");
	cmd->add_option("--prefix", a->prefix, "find numbers are PREFIX + the number (e.g. 1043-)");
	cmd->add_option("--first", a->first, "the first find number")
	    ->check(CLI::Range(0, 1'000'000'000));
	cmd->add_option("--count", a->count, "how many labels")->check(CLI::Range(1, 10'000));
	cmd->add_option("--csv", a->csv,
	    "labels from a CSV file instead (header: site,trench,context,find,material)");
	cmd->add_option(
	       "-o,--out", a->out, "the sheet, SVG; past 21 labels OUT-2.svg, OUT-3.svg, ...")
	    ->required();
	cmd->callback([a, &exitCode] {
		std::vector<FindRecord> labels;
		if (!a->csv.empty()) {
			if (Status s = readCsv(a->csv, labels); !s.ok()) {
				exitCode = reportError(s);
				return;
			}
		} else {
			if (a->count <= 0) {
				exitCode = reportError({StatusCode::InvalidArgument,
				    "labels needs --count N or --csv FILE"});
				return;
			}
			for (int k = 0; k < a->count; ++k) {
				FindRecord r;
				for (auto [f, v] :
				    {std::pair {"site", &a->site}, std::pair {"trench", &a->trench},
					std::pair {"context", &a->context},
					std::pair {"material", &a->material}})
					if (!v->empty())
						r[f] = *v;
				r["find"] = a->prefix + std::to_string(a->first + k);
				labels.push_back(std::move(r));
			}
		}
		if (labels.empty()) {
			exitCode = reportError(
			    {StatusCode::InvalidArgument, a->csv + ": no labels in it"});
			return;
		}
		const fs::path out(a->out);
		const std::string stem = out.stem().string(),
				  ext = out.has_extension() ? out.extension().string() : ".svg";
		for (size_t from = 0, page = 1; from < labels.size();
		     from += kLabelsPerSheet, ++page) {
			const std::vector<FindRecord> part(labels.begin() + static_cast<long>(from),
			    labels.begin()
				+ static_cast<long>(
				    std::min(labels.size(), from + kLabelsPerSheet)));
			const LabelSheet sheet = labelSheetSvg(part);
			if (!sheet.status.ok()) {
				exitCode = reportError(sheet.status);
				return;
			}
			const fs::path file = page == 1
			    ? out
			    : out.parent_path() / (stem + "-" + std::to_string(page) + ext);
			if (Status s = writeFileAtomic(file, sheet.svg); !s.ok()) {
				exitCode = reportError(s);
				return;
			}
			std::printf("%s (%zu labels)\n", file.c_str(), part.size());
		}
		exitCode = 0;
	});
}

} // namespace relicscan::station
