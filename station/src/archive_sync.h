#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "relicscan/common/status.h"
#include "station_config.h"

namespace relicscan::station
{

class ScanStore;

/*
 * Every stored scan copied to the project's archive as a BagIt bag, by rclone as a subprocess
 * ([archive] in the config): no sync protocol of our own. The bag of scan <id> goes to
 * <remote>/<id>/ (bagit.txt, bag-info.txt, the manifests, data/<the scan's files>); a scan counts
 * as archived only after every file of the bag was read back from the remote and its SHA-256
 * matched the bag's manifests.
 *
 * The queue is <state>/archive/queue.json, written whole (temporary, fsync, rename, fsync of the
 * folder) at every change of a scan's state; the tag files of a bag being sent are kept in
 * <state>/archive/bags/<id>/ (written the same way), so a retry sends the same bag. A restart, a
 * crash or a power cut loses nothing (every stored scan not archived is queued again: a "sending"
 * one is sent again, rclone copy --checksum skipping what arrived whole) and repeats nothing (an
 * archived scan is never sent again). Nothing on the station is deleted by syncing; with
 * [storage] free_archived archived scans are removed, oldest first, while the disk holds less
 * than min_free_mb.
 */

enum class ArchiveState { Queued, Sending, Archived, Failed };
const char *archiveStateName(ArchiveState state);

struct ArchiveRecord {
	ArchiveState state = ArchiveState::Queued;
	int attempts = 0; // rclone runs of this scan that failed
	std::string reason; // why the last attempt failed
	std::string queuedAt, archivedAt; // ISO 8601 UTC
	uint64_t bytes = 0; // the bag's files, once planned
	bool freed = false; // removed from the station by [storage] free_archived
	bool resend = false; // the last read-back did not match: upload every file again
};

/* The queue file: {"version": 1, "scans": {id: record}}. A missing file is an empty queue. */
Status loadArchiveQueue(
    const std::filesystem::path &file, std::map<std::string, ArchiveRecord> &out);
Status saveArchiveQueue(
    const std::filesystem::path &file, const std::map<std::string, ArchiveRecord> &queue);

/* A child process's end. */
struct ProcessResult {
	Status status; // ok when it exited 0
	int exitCode = -1; // its exit code, or 128 + the signal that ended it
	std::string out; // its stdout (at most 16 MiB)
	bool cancelled = false;
};

/* The file that name (no '/') runs from PATH, or name itself when it holds a '/'; "" when none. */
std::string findExecutable(const std::string &name);

/* Runs argv (argv[0] a path: findExecutable) without a shell: stdin /dev/null, stdout collected,
 * each line of stderr handed to onStderrLine (on this thread); every other descriptor closed in
 * the child; at nice 19 and the idle I/O class (the scan's work comes first); killed with the
 * thread that started it (PR_SET_PDEATHSIG). cancel is looked at every 100 ms: SIGTERM, then
 * SIGKILL after 2 s. */
ProcessResult runProcess(const std::vector<std::string> &argv,
    const std::function<void(const std::string &line)> &onStderrLine,
    const std::atomic<bool> &cancel);

/* rclone's "name:path" joined with a folder below it. */
std::string remoteJoin(const std::string &remote, const std::string &folder);

class ArchiveSync
{
    public:
	ArchiveSync(ScanStore &store, const StationConfig &config);
	~ArchiveSync();
	ArchiveSync(const ArchiveSync &) = delete;
	ArchiveSync &operator=(const ArchiveSync &) = delete;

	/* Loads the queue (a "sending" scan becomes queued again) and starts the sending thread. */
	Status start();
	/* Ends the running rclone (SIGTERM) and joins the thread. */
	void stop();
	/* A scan was stored: look at the store now rather than at the next round. */
	void wake();
	/* A scan's record was edited (its find.json and manifest changed): its bag is planned and
	 * sent again, after the send under way if it is the one being sent. */
	void recordChanged(const std::string &id);

	/* {"state": "queued" | "sending" | "archived" | "failed", "reason", "attempts",
	 * "archived_at", "progress" (sending: phase, bytes, total_bytes, speed_bps, eta_s),
	 * "retry_in_s"}; null for a scan the queue does not hold yet. */
	nlohmann::json stateOf(const std::string &id) const;
	/* The whole queue for /status: remote, counts per state, the scan being sent. */
	nlohmann::json status() const;

	/* [storage] free_archived: removes archived scans, oldest first, while the state dir's file
	 * system has less than minFreeMb free. The number removed. */
	int freeArchived(int64_t minFreeMb);

    private:
	void loop();
	void reconcile();
	Status persistLocked();
	Status prepareBag(const std::string &id, std::vector<std::string> &payload,
	    std::map<std::string, std::string> &expected, uint64_t &bytes);
	Status sendBag(const std::string &id, const std::vector<std::string> &payload, bool resend);
	Status verifyBag(const std::string &id, const std::map<std::string, std::string> &expected);
	Status rclone(
	    const std::string &phase, std::vector<std::string> args, std::string *out = nullptr);
	void setState(const std::string &id, ArchiveState state, const std::string &reason = {});

	ScanStore &store_;
	StationConfig::Archive config_;
	std::string stationName_;
	bool freeArchived_ = false;
	int64_t minFreeMb_ = 0;
	std::filesystem::path dir_, queueFile_;
	std::string rcloneBinary_;

	mutable std::mutex mutex_;
	std::condition_variable cv_;
	std::map<std::string, ArchiveRecord> queue_;
	std::string current_;
	std::set<std::string> changedWhileSending_; // recordChanged during their send
	nlohmann::json progress_;
	int64_t retryAtMs_ = 0; // steady clock: no attempt before this (the backoff)
	int backoffS_ = 0;
	bool woken_ = false;
	std::atomic<bool> stop_ {false};
	std::thread thread_;
};

} // namespace relicscan::station
