#include "bagit.h"

#include <algorithm>
#include <ctime>
#include <fstream>

#include <set>
#include <sstream>

#include <sys/stat.h>

#include <nlohmann/json.hpp>

#include "find_record.h"
#include "relicscan/common/atomic_dir.h"
#include "scan_store.h"

namespace relicscan::station
{

namespace fs = std::filesystem;

namespace
{

constexpr const char *kPayloadManifest = "manifest-sha256.txt";
constexpr const char *kTagManifest = "tagmanifest-sha256.txt";

/* RFC 8493 2.1.3: CR, LF and % in a manifest's file path are percent-encoded. */
std::string encodePath(const std::string &p)
{
	std::string out;
	for (char c : p) {
		if (c == '\r')
			out += "%0D";
		else if (c == '\n')
			out += "%0A";
		else if (c == '%')
			out += "%25";
		else
			out += c;
	}
	return out;
}

std::string decodePath(const std::string &p)
{
	std::string out;
	for (size_t k = 0; k < p.size(); k++) {
		if (p[k] == '%' && k + 2 < p.size()) {
			const std::string hex = p.substr(k + 1, 2);
			if (hex == "0D" || hex == "0d")
				out += '\r';
			else if (hex == "0A" || hex == "0a")
				out += '\n';
			else if (hex == "25")
				out += '%';
			else {
				out += p[k];
				continue;
			}
			k += 2;
		} else
			out += p[k];
	}
	return out;
}

Status readText(const fs::path &p, std::string &out)
{
	std::ifstream in(p, std::ios::binary);
	if (!in)
		return {StatusCode::NotFound, p.filename().string() + " is missing"};
	std::ostringstream s;
	s << in.rdbuf();
	out = s.str();
	return {};
}

/* "checksum path" lines of a manifest: path -> checksum; a malformed line is an error. */
Status parseManifest(
    const std::string &text, const char *name, std::map<std::string, std::string> &out)
{
	std::istringstream in(text);
	std::string line;
	int n = 0;
	while (std::getline(in, line)) {
		n++;
		if (!line.empty() && line.back() == '\r')
			line.pop_back();
		if (line.empty())
			continue;
		const size_t sp = line.find_first_of(" \t");
		const size_t start
		    = sp == std::string::npos ? sp : line.find_first_not_of(" \t", sp);
		if (sp == std::string::npos || start == std::string::npos || sp != 64)
			return {StatusCode::BadInput,
			    std::string(name) + " line " + std::to_string(n)
				+ " is not \"checksum path\""};
		out[decodePath(line.substr(start))] = line.substr(0, sp);
	}
	return {};
}

} // namespace

BagInfo scanBagInfo(const fs::path &scan, const std::string &organization)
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
	}
	/* The find's record (find.json, find_record.h): its fields and how often it was edited. */
	RecordFile record;
	if (readRecord(scan, record).ok() && record.present) {
		static const std::pair<const char *, const char *> kLabels[] = {
		    {"site", "Find-Site"}, {"trench", "Find-Trench"}, {"context", "Find-Context"},
		    {"find", "Find-Number"}, {"material", "Find-Material"}, {"operator", "Scan-Operator"},
		    {"notes", "Find-Notes"}};
		for (const auto &[field, label] : kLabels)
			if (record.record.count(field))
				info.emplace_back(label, record.record.at(field));
		info.emplace_back("Find-Record-Edits", std::to_string(record.log.size()));
	}
	return info;
}

std::string baggingDateToday()
{
	const std::time_t now = std::time(nullptr);
	std::tm tm {};
	gmtime_r(&now, &tm);
	char buf[16];
	std::strftime(buf, sizeof(buf), "%Y-%m-%d", &tm);
	return buf;
}

BagPlan planBag(const fs::path &scanDir, const BagInfo &info, const std::string &baggingDate)
{
	BagPlan plan;
	std::error_code ec;
	if (!fs::is_directory(scanDir, ec)) {
		plan.status = {StatusCode::NotFound, scanDir.string() + " is not a folder"};
		return plan;
	}
	uint64_t octets = 0;
	for (auto it = fs::recursive_directory_iterator(scanDir, ec);
	     !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
		const fs::path rel = fs::relative(it->path(), scanDir);
		struct stat st {
		};
		if (::lstat(it->path().c_str(), &st) != 0) {
			plan.status = {StatusCode::IoError, rel.string() + ": cannot be read"};
			return plan;
		}
		if (S_ISDIR(st.st_mode))
			continue;
		if (!S_ISREG(st.st_mode) || st.st_nlink != 1) {
			plan.status = {StatusCode::BadInput,
			    rel.string() + ": not a regular file of one link; a bag takes none"};
			return plan;
		}
		BagFile f;
		f.path = rel.generic_string();
		f.size = static_cast<uint64_t>(st.st_size);
		f.sha256 = sha256File(it->path(), plan.status);
		if (!plan.status.ok())
			return plan;
		octets += f.size;
		plan.payload.push_back(std::move(f));
	}
	if (ec) {
		plan.status = {StatusCode::IoError, scanDir.string() + ": " + ec.message()};
		return plan;
	}
	std::sort(plan.payload.begin(), plan.payload.end(),
	    [](const BagFile &a, const BagFile &b) { return a.path < b.path; });
	std::string manifest;
	for (const BagFile &f : plan.payload)
		manifest += f.sha256 + "  data/" + encodePath(f.path) + "\n";
	std::string bagInfo = "Bagging-Date: " + baggingDate + "\n";
	bagInfo += "Payload-Oxum: " + std::to_string(octets) + "."
	    + std::to_string(plan.payload.size()) + "\n";
	bagInfo += "Bag-Software-Agent: relicscan\n";
	for (const auto &[label, value] : info) {
		std::string v = value;
		std::replace(v.begin(), v.end(), '\n', ' ');
		std::replace(v.begin(), v.end(), '\r', ' ');
		if (!v.empty())
			bagInfo += label + ": " + v + "\n";
	}
	plan.tags["bagit.txt"] = "BagIt-Version: 1.0\nTag-File-Character-Encoding: UTF-8\n";
	plan.tags["bag-info.txt"] = bagInfo;
	plan.tags[kPayloadManifest] = manifest;
	std::string tagManifest;
	for (const char *t : {"bagit.txt", "bag-info.txt", kPayloadManifest}) {
		const std::string h = sha256Text(plan.tags[t], plan.status);
		if (!plan.status.ok())
			return plan;
		tagManifest += h + "  " + t + "\n";
	}
	plan.tags[kTagManifest] = tagManifest;
	return plan;
}

Status writeBagFolder(const BagPlan &plan, const fs::path &scanDir, const fs::path &target)
{
	if (!plan.status.ok())
		return plan.status;
	StagedDir staged;
	if (Status s = staged.open(target); !s.ok())
		return s;
	for (const auto &[name, text] : plan.tags)
		if (Status s = writeFileAtomic(staged.file(name), text); !s.ok())
			return s;
	std::error_code ec;
	for (const BagFile &f : plan.payload) {
		const fs::path to = staged.path() / "data" / f.path;
		fs::create_directories(to.parent_path(), ec);
		if (!ec)
			fs::copy_file(
			    scanDir / f.path, to, fs::copy_options::overwrite_existing, ec);
		if (ec)
			return {StatusCode::IoError, "bag: data/" + f.path + ": " + ec.message()};
		if (Status s = fsyncPath(to); !s.ok())
			return s;
	}
	return staged.commit();
}

Status validateBag(const fs::path &bagDir)
{
	std::string text;
	if (Status s = readText(bagDir / "bagit.txt", text); !s.ok())
		return {StatusCode::BadInput, "not a bag: " + s.message()};
	if (text.find("BagIt-Version: 1.0") == std::string::npos
	    || text.find("Tag-File-Character-Encoding: UTF-8") == std::string::npos)
		return {
		    StatusCode::BadInput, "bagit.txt does not declare BagIt-Version 1.0 and UTF-8"};
	if (Status s = readText(bagDir / kPayloadManifest, text); !s.ok())
		return {StatusCode::BadInput, "no payload manifest: " + s.message()};
	std::map<std::string, std::string> listed;
	if (Status s = parseManifest(text, kPayloadManifest, listed); !s.ok())
		return s;
	/* Every file under data/ listed, every listed file there with its checksum. */
	std::set<std::string> found;
	uint64_t octets = 0;
	std::error_code ec;
	if (!fs::is_directory(bagDir / "data", ec))
		return {StatusCode::BadInput, "the bag has no data/ folder"};
	for (auto it = fs::recursive_directory_iterator(bagDir / "data", ec);
	     !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
		if (it->is_directory())
			continue;
		const std::string rel = fs::relative(it->path(), bagDir).generic_string();
		found.insert(rel);
		octets += it->file_size();
		if (!listed.count(rel))
			return {StatusCode::BadInput,
			    rel + " is in the payload but not in " + kPayloadManifest};
	}
	for (const auto &[path, sum] : listed) {
		if (!found.count(path))
			return {StatusCode::BadInput,
			    path + " is in " + std::string(kPayloadManifest)
				+ " but not in the bag"};
		Status st;
		if (sha256File(bagDir / path, st) != sum || !st.ok())
			return {StatusCode::BadInput,
			    path + ": its SHA-256 differs from the manifest's"};
	}
	/* The tag manifest. */
	std::map<std::string, std::string> tags;
	if (readText(bagDir / kTagManifest, text).ok()) {
		if (Status s = parseManifest(text, kTagManifest, tags); !s.ok())
			return s;
		for (const auto &[path, sum] : tags) {
			Status st;
			if (sha256File(bagDir / path, st) != sum || !st.ok())
				return {StatusCode::BadInput,
				    path + ": its SHA-256 differs from the tag manifest's"};
		}
	}
	/* Payload-Oxum: octets.streams. */
	if (readText(bagDir / "bag-info.txt", text).ok()) {
		const size_t at = text.find("Payload-Oxum: ");
		if (at != std::string::npos) {
			const std::string want
			    = std::to_string(octets) + "." + std::to_string(found.size());
			const size_t end = text.find('\n', at);
			const std::string got = text.substr(at + 14, end - at - 14);
			if (got != want)
				return {StatusCode::BadInput,
				    "Payload-Oxum says " + got + ", the payload is " + want};
		}
	}
	return {};
}

} // namespace relicscan::station
