#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "relicscan/common/status.h"

namespace relicscan::station
{

/* A BagIt 1.0 package (RFC 8493) of one stored scan: the scan's files as the payload (data/), the
 * tag files bagit.txt and bag-info.txt, and the SHA-256 payload and tag manifests. Digital
 * archives and repositories take bags as they are; the checksums travel with the files. */

struct BagFile {
	std::string path; // relative to the scan folder, '/' separated (data/<path> in the bag)
	uint64_t size = 0;
	std::string sha256;
};

/* What bag-info.txt says besides what the bag itself gives (Bagging-Date, Payload-Oxum,
 * Bag-Software-Agent): labels in the order given ("Source-Organization", "External-Identifier",
 * the find's record: "Site", "Context", ...). */
using BagInfo = std::vector<std::pair<std::string, std::string>>;

struct BagPlan {
	Status status;
	std::vector<BagFile> payload; // sorted by path
	std::map<std::string, std::string> tags; // tag file name -> its content
};

/* bag-info.txt's labels of a stored scan: Source-Organization (when given), External-Identifier
 * (the scan's id), Scan-Date (its manifest's "started") and the find's record when the scan has
 * one (find.json: Find-Site, Find-Trench, Find-Context, Find-Number, Find-Material, Scan-Operator,
 * Find-Notes for the fields set, and Find-Record-Edits, the number of edits in its log). */
BagInfo scanBagInfo(const std::filesystem::path &scanDir, const std::string &organization);

/* Today's date in UTC, YYYY-MM-DD (Bagging-Date). */
std::string baggingDateToday();

/* The bag of the scan folder scanDir (every regular file below it, read and hashed; symlinks
 * and files of several links refused), with info's labels and baggingDate (YYYY-MM-DD). */
BagPlan planBag(
    const std::filesystem::path &scanDir, const BagInfo &info, const std::string &baggingDate);

/* Writes the bag as the folder target (written under a temporary name, fsynced, renamed):
 * target/bagit.txt, bag-info.txt, the manifests, and data/ with the payload copied. */
Status writeBagFolder(
    const BagPlan &plan, const std::filesystem::path &scanDir, const std::filesystem::path &target);

/* RFC 8493's rules on a bag folder: bagit.txt declares version 1.0 and UTF-8; a payload manifest
 * (manifest-sha256.txt) lists every file under data/ and nothing else, each checksum right;
 * the tag manifest's checksums are right; Payload-Oxum, when given, matches. The first rule
 * broken, as one line; ok when none is. */
Status validateBag(const std::filesystem::path &bagDir);

} // namespace relicscan::station
