#pragma once

#include "bagit.h"

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "relicscan/common/status.h"

namespace relicscan::station {

/*
 * The station's storage, crash-safe:
 *
 *   <state>/scans/<id>/                 a complete scan: manifest.json + its files
 *   <state>/scans/<id>/renders/<rid>/   a saved re-render: its files + its own manifest.json
 *   <state>/.incoming/<name>/           work in progress (removed at open(): a crash's leftovers)
 *   <state>/.trash/                     scans being deleted (emptied at open())
 *   <state>/calibration/current.yml     the calibration in use (+ current.json, its figures),
 *                                       earlier ones as YYYYMMDD-HHMMSS.yml / .json
 *
 * A scan is written under .incoming/ and renamed into scans/ (renameat2 RENAME_NOREPLACE) only
 * after every file, every folder under it and .incoming itself are fsynced; then scans/ is
 * fsynced. A power cut at any moment leaves no trace of the scan or the whole scan. Nothing in
 * scans/ is changed afterwards except by adding a render folder (written the same way) or by
 * remove().
 */

/* YYYYMMDD-HHMMSS-NN with a real date and time (month 01-12, day 01-31, hour 00-23, ...). */
bool isValidScanId(std::string_view id);
/* r-YYYYMMDD-HHMMSS-NN */
bool isValidRenderId(std::string_view id);
/* [a-z0-9_]+(\.[a-z0-9]+)+, at most 64 characters: no '/', no "..", no NUL, no capitals. */
bool isValidFileName(std::string_view name);
/* "image/png", "application/json", "application/x-yaml", "application/octet-stream" (ply, ...). */
const char *contentTypeFor(std::string_view name);
/* Lower-case hex SHA-256 of a file (OpenSSL EVP); empty and status set on failure. */
std::string sha256File(const std::filesystem::path &path, Status &status);
/* The same of a text in memory (a BagIt tag file). */
std::string sha256Text(std::string_view text, Status &status);

struct ScanSummary {
	std::string id;
	std::string status;   // the manifest's ("complete")
	std::string started;  // ISO 8601 UTC from the manifest
	uint64_t points = 0;  // manifest points.final (0 if absent)
	bool hasUnfolded = false;
	/* A sherd's scan (manifest unfold.sherd): arc_deg and, with a rim, rim_diameter_mm,
	 * rim_diameter_sd_mm and rim_eve; null otherwise. */
	nlohmann::json sherd;
};

/* A stored file, resolved and checked: the id and name are valid, the name is listed in the
 * manifest, the file is a regular file (not a symlink) inside the scan's folder. */
struct StoredFile {
	Status status; // NotFound for anything that does not resolve
	std::filesystem::path path;
	uint64_t size = 0;
	std::string sha256;
	const char *contentType = "application/octet-stream";
};

class ScanStore;

/* A scan or render being written under .incoming/. Write files into path(); commit() finishes
 * the manifest (adds "files": {name: {size, sha256}} for every regular file below path() but
 * manifest.json itself, recursively with '/' in the names), writes manifest.json, fsyncs
 * everything and renames into place. Destroyed without commit(): the folder is removed. */
class StagedScan
{
public:
	~StagedScan();
	StagedScan(const StagedScan &) = delete;
	StagedScan &operator=(const StagedScan &) = delete;

	const std::filesystem::path &path() const { return path_; }
	std::filesystem::path file(std::string_view name) const { return path_ / name; }
	const std::string &id() const { return id_; } // scan id, or render id for a render
	/* manifest: the caller's document; "files" is set here. Returns the final manifest. */
	Status commit(nlohmann::json manifest, nlohmann::json *written = nullptr);

private:
	friend class ScanStore;
	StagedScan() = default;
	std::filesystem::path path_;   // .incoming/<name>
	std::filesystem::path target_; // scans/<id> or scans/<id>/renders/<rid>
	std::string id_;
	bool committed_ = false;
};

class ScanStore
{
public:
	/* Creates the folders as needed (0750) and removes leftovers of .incoming/ and .trash/,
	 * logging each; removedLeftovers() lists them. */
	Status open(const std::filesystem::path &stateDir);
	const std::filesystem::path &stateDir() const { return stateDir_; }
	const std::vector<std::string> &removedLeftovers() const { return removed_; }

	/* A new id from the UTC clock, NN the first free 00..99 for that second (scans and
	 * .incoming both checked); thread-safe. Empty when all 100 are taken. */
	std::string newScanId();

	/* Starts writing scan id (Internal if it exists already). */
	Status beginScan(const std::string &id, std::unique_ptr<StagedScan> &out);
	/* Starts writing a render of a stored scan under a new render id. */
	Status beginRender(const std::string &scanId, std::unique_ptr<StagedScan> &out);

	/* Complete scans, newest first. Folders whose manifest does not read are skipped (logged). */
	std::vector<ScanSummary> list() const;
	bool exists(std::string_view id) const;
	Status readManifest(std::string_view id, nlohmann::json &manifest) const;
	Status readRenderManifest(std::string_view id, std::string_view rid, nlohmann::json &manifest) const;
	/* Absolute folder of a stored scan ("" for an invalid id). */
	std::filesystem::path scanDir(std::string_view id) const;

	StoredFile file(std::string_view id, std::string_view name) const;
	StoredFile renderFile(std::string_view id, std::string_view rid, std::string_view name) const;

	/* The whole scan folder as a tar (libarchive, ustar/pax), entries "<id>/<name>", streamed to
	 * sink in pieces (sink returns false to stop: the client went away). */
	Status writeArchive(std::string_view id, const std::function<bool(const char *data, size_t size)> &sink,
			    const BagPlan *bag = nullptr) const;

	/* A saved render and the bytes its folder holds. */
	struct RenderUse {
		std::string scanId, renderId;
		uint64_t bytes = 0;
	};
	/* Every saved render of every scan, oldest first (render ids are their UTC creation times). */
	std::vector<RenderUse> renders() const;
	/* Removes scans/<id>/renders/<rid> (through .trash/, as remove()). NotFound when absent. */
	Status removeRender(std::string_view id, std::string_view rid);

	/* Renames scans/<id> into .trash/, fsyncs scans/, then removes it. NotFound when absent. */
	Status remove(std::string_view id);

	/* Free space of the state dir's file system for an unprivileged user, MiB. */
	int64_t freeMb() const;

	/* Recomputes every file's sha256 and compares it with the manifest (crash tests, fsck). */
	Status verify(std::string_view id) const;

	/* Calibration. current.yml may be absent. install() moves the current pair (if any) to
	 * YYYYMMDD-HHMMSS.yml/.json (by the current one's creation time), then writes yml and the
	 * figures as current.yml / current.json atomically (fsynced). */
	std::filesystem::path currentCalibration() const; // "" when there is none
	Status readCalibrationInfo(nlohmann::json &figures) const;
	Status installCalibration(const std::filesystem::path &ymlFile, const nlohmann::json &figures);

private:
	std::filesystem::path stateDir_, scans_, incoming_, trash_, calibration_;
	std::vector<std::string> removed_;
	mutable std::mutex idMutex_;
	/* The last ids handed out (under idMutex_): ids not yet begun are not taken twice. */
	std::string lastIdBase_;
	int lastIdNn_ = -1;
	std::string lastRenderScan_, lastRenderBase_;
	int lastRenderNn_ = -1;
};

} // namespace relicscan::station
