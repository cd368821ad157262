#include "archive_sync.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstring>
#include <ctime>
#include <fcntl.h>
#include <fstream>
#include <poll.h>
#include <sstream>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include "bagit.h"
#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/log.h"
#include "scan_store.h"

extern char **environ;

namespace relicscan::station
{

namespace fs = std::filesystem;
using nlohmann::json;

namespace
{

auto logger()
{
	return log::category("archive");
}

std::string isoNow()
{
	const std::time_t now = std::time(nullptr);
	std::tm tm {};
	gmtime_r(&now, &tm);
	char buf[32];
	std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
	return buf;
}

int64_t steadyMs()
{
	return std::chrono::duration_cast<std::chrono::milliseconds>(
	    std::chrono::steady_clock::now().time_since_epoch())
	    .count();
}

ArchiveState stateFromName(const std::string &s)
{
	if (s == "sending")
		return ArchiveState::Sending;
	if (s == "archived")
		return ArchiveState::Archived;
	if (s == "failed")
		return ArchiveState::Failed;
	return ArchiveState::Queued;
}

/* "checksum  path" lines (a BagIt manifest, rclone hashsum's output) into path -> checksum. */
std::map<std::string, std::string> checksumLines(const std::string &text)
{
	std::map<std::string, std::string> out;
	std::istringstream in(text);
	std::string line;
	while (std::getline(in, line)) {
		const auto sp = line.find("  ");
		if (sp == std::string::npos || sp == 0)
			continue;
		out[line.substr(sp + 2)] = line.substr(0, sp);
	}
	return out;
}

std::string readText(const fs::path &p)
{
	std::ifstream in(p, std::ios::binary);
	std::ostringstream s;
	s << in.rdbuf();
	return s.str();
}

constexpr size_t kMaxStdout = size_t(16) << 20;

} // namespace

const char *archiveStateName(ArchiveState state)
{
	switch (state) {
	case ArchiveState::Sending:
		return "sending";
	case ArchiveState::Archived:
		return "archived";
	case ArchiveState::Failed:
		return "failed";
	default:
		return "queued";
	}
}

Status loadArchiveQueue(const fs::path &file, std::map<std::string, ArchiveRecord> &out)
{
	out.clear();
	std::error_code ec;
	if (!fs::exists(file, ec))
		return {};
	const json doc = json::parse(readText(file), nullptr, false);
	if (!doc.is_object() || !doc.contains("scans") || !doc["scans"].is_object())
		return {StatusCode::BadInput, file.string() + " is not an archive queue"};
	for (const auto &[id, r] : doc["scans"].items()) {
		if (!isValidScanId(id) || !r.is_object())
			continue;
		ArchiveRecord rec;
		rec.state = stateFromName(r.value("state", std::string("queued")));
		rec.attempts = r.value("attempts", 0);
		rec.reason = r.value("reason", std::string());
		rec.queuedAt = r.value("queued_at", std::string());
		rec.archivedAt = r.value("archived_at", std::string());
		rec.bytes = r.value("bytes", uint64_t(0));
		rec.freed = r.value("freed", false);
		rec.resend = r.value("resend", false);
		out[id] = rec;
	}
	return {};
}

Status saveArchiveQueue(const fs::path &file, const std::map<std::string, ArchiveRecord> &queue)
{
	json scans = json::object();
	for (const auto &[id, r] : queue) {
		json j {{"state", archiveStateName(r.state)}, {"attempts", r.attempts},
		    {"queued_at", r.queuedAt}, {"bytes", r.bytes}};
		if (!r.reason.empty())
			j["reason"] = r.reason;
		if (!r.archivedAt.empty())
			j["archived_at"] = r.archivedAt;
		if (r.freed)
			j["freed"] = true;
		if (r.resend)
			j["resend"] = true;
		scans[id] = std::move(j);
	}
	return writeFileAtomic(file, json {{"version", 1}, {"scans", scans}}.dump(1) + "\n");
}

std::string findExecutable(const std::string &name)
{
	if (name.find('/') != std::string::npos)
		return ::access(name.c_str(), X_OK) == 0 ? name : std::string();
	const char *path = std::getenv("PATH");
	std::istringstream dirs(path ? path : "/usr/local/bin:/usr/bin:/bin");
	std::string dir;
	while (std::getline(dirs, dir, ':')) {
		const std::string candidate = (dir.empty() ? "." : dir) + "/" + name;
		struct stat st;
		if (::stat(candidate.c_str(), &st) == 0 && S_ISREG(st.st_mode)
		    && ::access(candidate.c_str(), X_OK) == 0)
			return candidate;
	}
	return {};
}

std::string remoteJoin(const std::string &remote, const std::string &folder)
{
	if (remote.empty() || remote.back() == ':' || remote.back() == '/')
		return remote + folder;
	return remote + "/" + folder;
}

ProcessResult runProcess(const std::vector<std::string> &argv,
    const std::function<void(const std::string &line)> &onStderrLine,
    const std::atomic<bool> &cancel)
{
	ProcessResult r;
	if (argv.empty() || argv[0].empty()) {
		r.status = {StatusCode::NotFound, "no program to run"};
		return r;
	}
	std::vector<char *> args;
	for (const std::string &a : argv)
		args.push_back(const_cast<char *>(a.c_str()));
	args.push_back(nullptr);

	int out[2], err[2];
	if (::pipe2(out, O_CLOEXEC) < 0) {
		r.status = {StatusCode::IoError, std::string("pipe: ") + std::strerror(errno)};
		return r;
	}
	if (::pipe2(err, O_CLOEXEC) < 0) {
		r.status = {StatusCode::IoError, std::string("pipe: ") + std::strerror(errno)};
		::close(out[0]);
		::close(out[1]);
		return r;
	}
	const int devnull = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
	const pid_t parent = ::getpid();
	const pid_t pid = ::fork();
	if (pid == 0) {
		/* The child: only async-signal-safe calls until exec. */
		::prctl(PR_SET_PDEATHSIG, SIGKILL);
		if (::getppid() != parent)
			::_exit(127);
		::setpriority(PRIO_PROCESS, 0, 19);
		::syscall(
		    SYS_ioprio_set, 1 /* IOPRIO_WHO_PROCESS */, 0, 3 << 13 /* IOPRIO_CLASS_IDLE */);
		sigset_t none;
		sigemptyset(&none);
		::sigprocmask(
		    SIG_SETMASK, &none, nullptr); // the daemon blocks SIGTERM in every thread
		struct sigaction dfl {
		};
		dfl.sa_handler = SIG_DFL;
		::sigaction(SIGPIPE, &dfl, nullptr);
		::dup2(devnull, 0);
		::dup2(out[1], 1);
		::dup2(err[1], 2);
		if (::syscall(SYS_close_range, 3U, ~0U, 0U) != 0)
			for (int fd = 3; fd < 4096; ++fd)
				::close(fd);
		::execve(args[0], args.data(), environ);
		::_exit(127);
	}
	const int forkErr = errno;
	::close(out[1]);
	::close(err[1]);
	if (devnull >= 0)
		::close(devnull);
	if (pid < 0) {
		::close(out[0]);
		::close(err[0]);
		r.status = {StatusCode::IoError, std::string("fork: ") + std::strerror(forkErr)};
		return r;
	}

	std::string errBuf;
	bool outOpen = true, errOpen = true;
	int64_t killAt = -1; // SIGKILL after the SIGTERM's grace
	while (outOpen || errOpen) {
		if (cancel && killAt < 0) {
			::kill(pid, SIGTERM);
			killAt = steadyMs() + 2000;
			r.cancelled = true;
		}
		if (killAt >= 0 && steadyMs() > killAt) {
			::kill(pid, SIGKILL);
			killAt = INT64_MAX;
		}
		pollfd p[2]
		    = {{outOpen ? out[0] : -1, POLLIN, 0}, {errOpen ? err[0] : -1, POLLIN, 0}};
		if (::poll(p, 2, 100) < 0 && errno != EINTR)
			break;
		char buf[16384];
		if (outOpen && (p[0].revents & (POLLIN | POLLHUP | POLLERR))) {
			const ssize_t n = ::read(out[0], buf, sizeof buf);
			if (n > 0 && r.out.size() < kMaxStdout)
				r.out.append(buf, size_t(n));
			else if (n == 0 || (n < 0 && errno != EINTR && errno != EAGAIN))
				outOpen = false;
		}
		if (errOpen && (p[1].revents & (POLLIN | POLLHUP | POLLERR))) {
			const ssize_t n = ::read(err[0], buf, sizeof buf);
			if (n > 0) {
				errBuf.append(buf, size_t(n));
				for (size_t nl; (nl = errBuf.find('\n')) != std::string::npos;
				     errBuf.erase(0, nl + 1))
					if (onStderrLine)
						onStderrLine(errBuf.substr(0, nl));
				if (errBuf.size() > (size_t(1) << 20))
					errBuf.clear();
			} else if (n == 0 || (n < 0 && errno != EINTR && errno != EAGAIN)) {
				errOpen = false;
			}
		}
	}
	if (!errBuf.empty() && onStderrLine)
		onStderrLine(errBuf);
	::close(out[0]);
	::close(err[0]);
	int st = 0;
	while (::waitpid(pid, &st, 0) < 0 && errno == EINTR) { }
	r.exitCode = WIFEXITED(st) ? WEXITSTATUS(st) : WIFSIGNALED(st) ? 128 + WTERMSIG(st) : -1;
	if (r.exitCode != 0)
		r.status = {StatusCode::IoError,
		    argv[0] + " exited with "
			+ (WIFSIGNALED(st) ? std::string("signal ") + std::to_string(WTERMSIG(st))
					   : "code " + std::to_string(r.exitCode))};
	return r;
}

/* ---- ArchiveSync ------------------------------------------------------------------------ */

ArchiveSync::ArchiveSync(ScanStore &store, const StationConfig &config)
    : store_(store)
    , config_(config.archive)
    , stationName_(config.host.name)
    , freeArchived_(config.storage.freeArchived)
    , minFreeMb_(config.storage.minFreeMb)
{
}

ArchiveSync::~ArchiveSync()
{
	stop();
}

Status ArchiveSync::start()
{
	dir_ = store_.stateDir() / "archive";
	queueFile_ = dir_ / "queue.json";
	std::error_code ec;
	fs::create_directories(dir_ / "bags", ec);
	if (ec)
		return {StatusCode::IoError,
		    "cannot create " + (dir_ / "bags").string() + ": " + ec.message()};
	std::map<std::string, ArchiveRecord> q;
	if (Status st = loadArchiveQueue(queueFile_, q); !st.ok()) {
		/* Never torn by a crash (written whole); a damaged disk's: kept aside, every stored
		 * scan queued again (rclone copy --checksum skips what is on the remote already). */
		const fs::path aside = queueFile_.string() + ".unreadable";
		fs::rename(queueFile_, aside, ec);
		if (ec)
			return {StatusCode::IoError, st.message() + "; cannot move it aside: " + ec.message()};
		logger()->error("{}; kept as {}, every scan not on the remote will be sent again", st.message(),
				aside.string());
		q.clear();
	}
	int resumed = 0;
	for (auto &[id, r] : q)
		if (r.state == ArchiveState::Sending) {
			r.state = ArchiveState::Queued; // cut off by a crash or a stop: sent again
			++resumed;
		}
	rcloneBinary_ = findExecutable("rclone");
	{
		std::lock_guard lock(mutex_);
		queue_ = std::move(q);
	}
	logger()->info("archive to {} ({} scans in the queue file{}){}", config_.remote,
	    queue_.size(),
	    resumed ? ", " + std::to_string(resumed) + " cut off while sending" : std::string(),
	    rcloneBinary_.empty() ? "; rclone is not installed (apt-get install rclone)" : "");
	stop_ = false;
	thread_ = std::thread([this] { loop(); });
	return {};
}

void ArchiveSync::stop()
{
	stop_ = true;
	cv_.notify_all();
	if (thread_.joinable())
		thread_.join();
}

void ArchiveSync::wake()
{
	{
		std::lock_guard lock(mutex_);
		woken_ = true;
	}
	cv_.notify_all();
}

Status ArchiveSync::persistLocked()
{
	Status st = saveArchiveQueue(queueFile_, queue_);
	if (!st.ok())
		logger()->error("cannot write the archive queue: {}", st.message());
	return st;
}

void ArchiveSync::setState(const std::string &id, ArchiveState state, const std::string &reason)
{
	std::lock_guard lock(mutex_);
	auto it = queue_.find(id);
	if (it == queue_.end())
		return;
	it->second.state = state;
	it->second.reason = reason;
	(void)persistLocked();
}

void ArchiveSync::reconcile()
{
	std::vector<ScanSummary> scans = store_.list();
	std::lock_guard lock(mutex_);
	bool changed = false;
	std::map<std::string, bool> stored;
	for (const ScanSummary &s : scans) {
		stored[s.id] = true;
		if (!queue_.count(s.id)) {
			ArchiveRecord r;
			r.queuedAt = isoNow();
			queue_[s.id] = r;
			changed = true;
			logger()->info("{} queued", s.id);
		}
	}
	for (auto it = queue_.begin(); it != queue_.end();) {
		if (stored.count(it->first) || it->first == current_) {
			++it;
			continue;
		}
		if (it->second.state == ArchiveState::Archived) {
			if (!it->second.freed) {
				it->second.freed
				    = true; // removed from the station; the archive keeps it
				changed = true;
			}
			++it;
			continue;
		}
		logger()->info(
		    "{} was deleted before it was archived: out of the queue", it->first);
		std::error_code ec;
		fs::remove_all(dir_ / "bags" / it->first, ec);
		it = queue_.erase(it);
		changed = true;
	}
	if (changed)
		(void)persistLocked();
}

Status ArchiveSync::rclone(
    const std::string &phase, std::vector<std::string> args, std::string *out)
{
	if (rcloneBinary_.empty())
		rcloneBinary_ = findExecutable("rclone");
	if (rcloneBinary_.empty())
		return {StatusCode::NotFound, "rclone is not installed (apt-get install rclone)"};
	std::vector<std::string> argv {rcloneBinary_};
	argv.insert(argv.end(), args.begin(), args.end());
	const std::vector<std::string> common {"--config", config_.rcloneConfig.string(),
	    "--bwlimit", config_.bwlimit, "--use-json-log", "--stats", "1s", "--stats-log-level",
	    "NOTICE", "--retries", "1", "--low-level-retries", "2", "--contimeout", "5s",
	    "--timeout", "30s", "--cache-dir", (dir_ / "cache").string(), "--ask-password=false"};
	argv.insert(argv.end(), common.begin(), common.end());
	{
		std::lock_guard lock(mutex_);
		progress_ = {{"phase", phase}};
	}
	std::string lastError;
	ProcessResult r = runProcess(
	    argv,
	    [&](const std::string &line) {
		    const json j = json::parse(line, nullptr, false);
		    if (!j.is_object()) {
			    /* rclone's last line ("2026/12/24 04:38:01 Failed to copy: ...") is not
			     * JSON. */
			    const bool dated = line.size() > 20 && line[4] == '/' && line[7] == '/'
				&& line[13] == ':';
			    if (!line.empty())
				    lastError = dated ? line.substr(20) : line;
			    return;
		    }
		    if (j.contains("stats") && j["stats"].is_object()) {
			    const json &s = j["stats"];
			    std::lock_guard lock(mutex_);
			    progress_ = {{"phase", phase}, {"bytes", s.value("bytes", int64_t(0))},
				{"total_bytes", s.value("totalBytes", int64_t(0))},
				{"speed_bps", s.value("speed", 0.0)},
				{"eta_s",
				    s.contains("eta") && s["eta"].is_number() ? s["eta"]
									      : json(nullptr)},
				{"errors", s.value("errors", 0)}};
			    return;
		    }
		    const std::string level = j.value("level", std::string());
		    if (level == "error" || level == "critical" || level == "fatal") {
			    std::string msg = j.value("msg", std::string());
			    if (j.contains("object") && j["object"].is_string())
				    msg = j["object"].get<std::string>() + ": " + msg;
			    while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' '))
				    msg.pop_back();
			    lastError = msg;
		    }
	    },
	    stop_);
	if (r.cancelled)
		return {StatusCode::Internal, "stopped"};
	if (!r.status.ok())
		return {StatusCode::IoError,
		    "rclone " + args[0] + " (" + phase + ") exited with code "
			+ std::to_string(r.exitCode) + (lastError.empty() ? "" : ": " + lastError)};
	if (out)
		*out = std::move(r.out);
	return {};
}

Status ArchiveSync::prepareBag(const std::string &id, std::vector<std::string> &payload,
    std::map<std::string, std::string> &expected, uint64_t &bytes)
{
	const fs::path scanDir = store_.scanDir(id);
	const fs::path bags = dir_ / "bags", bag = bags / id;
	std::error_code ec;
	if (!fs::exists(bag / "files.txt", ec)) {
		BagInfo info = scanBagInfo(scanDir, config_.sourceOrganization);
		/* Scan ids are the station's clock: the station's name makes them unique in a
		 * project. */
		info.emplace_back("Internal-Sender-Identifier", stationName_ + "/" + id);
		BagPlan plan = planBag(scanDir, info, baggingDateToday());
		if (!plan.status.ok())
			return {plan.status.code(), "bagging: " + plan.status.message()};
		const fs::path tmp = bags / (".tmp-" + id);
		fs::remove_all(tmp, ec);
		fs::create_directories(tmp / "tags", ec);
		if (ec)
			return {StatusCode::IoError,
			    "cannot create " + tmp.string() + ": " + ec.message()};
		for (const auto &[name, text] : plan.tags)
			if (Status st = writeFileAtomic(tmp / "tags" / name, text); !st.ok())
				return st;
		std::string files;
		for (const BagFile &f : plan.payload)
			files += f.path + "\n";
		if (Status st = writeFileAtomic(tmp / "files.txt", files); !st.ok())
			return st;
		if (Status st = fsyncPath(tmp); !st.ok())
			return st;
		if (::rename(tmp.c_str(), bag.c_str()) != 0)
			return {StatusCode::IoError,
			    "cannot rename " + tmp.string() + ": " + std::strerror(errno)};
		if (Status st = fsyncPath(bags); !st.ok())
			return st;
	}
	payload.clear();
	std::istringstream files(readText(bag / "files.txt"));
	for (std::string line; std::getline(files, line);)
		if (!line.empty())
			payload.push_back(line);
	expected = checksumLines(readText(bag / "tags" / "manifest-sha256.txt"));
	for (const auto &[name, sum] :
	    checksumLines(readText(bag / "tags" / "tagmanifest-sha256.txt")))
		expected[name] = sum;
	Status st;
	expected["tagmanifest-sha256.txt"]
	    = sha256File(bag / "tags" / "tagmanifest-sha256.txt", st);
	if (!st.ok())
		return st;
	if (expected.size() != payload.size() + 4)
		return {StatusCode::BadInput, "the bag kept in " + bag.string() + " is not whole"};
	bytes = 0;
	for (const std::string &p : payload)
		bytes += fs::file_size(scanDir / p, ec);
	for (const auto &e : fs::directory_iterator(bag / "tags", ec))
		bytes += fs::file_size(e.path(), ec);
	return {};
}

Status ArchiveSync::sendBag(
    const std::string &id, const std::vector<std::string> &payload, bool resend)
{
	(void)payload;
	const fs::path bag = dir_ / "bags" / id;
	const std::string target = remoteJoin(config_.remote, id);
	std::vector<std::string> data {"copy", store_.scanDir(id).string(),
	    remoteJoin(target, "data"), "--files-from", (bag / "files.txt").string(), "--checksum",
	    "--no-traverse"};
	if (resend)
		data.push_back("--ignore-times");
	if (Status st = rclone("payload", data); !st.ok())
		return st;
	std::vector<std::string> tags {
	    "copy", (bag / "tags").string(), target, "--checksum", "--max-depth", "1"};
	if (resend)
		tags.push_back("--ignore-times");
	return rclone("tags", tags);
}

Status ArchiveSync::verifyBag(
    const std::string &id, const std::map<std::string, std::string> &expected)
{
	std::string out;
	if (Status st = rclone("verify",
		{"hashsum", "sha256", "--download", remoteJoin(config_.remote, id)}, &out);
	    !st.ok())
		return st;
	const std::map<std::string, std::string> got = checksumLines(out);
	for (const auto &[path, sum] : expected) {
		auto it = got.find(path);
		if (it == got.end())
			return {
			    StatusCode::BadInput, "read back: " + path + " is not on the remote"};
		if (it->second != sum)
			return {StatusCode::BadInput,
			    "read back: " + path + "'s SHA-256 on the remote is not the bag's"};
	}
	for (const auto &[path, sum] : got)
		if (!expected.count(path))
			return {StatusCode::BadInput,
			    "read back: the remote's bag holds " + path
				+ ", which the bag does not list"};
	return {};
}

void ArchiveSync::loop()
{
	int64_t nextReconcile = 0;
	while (!stop_) {
		if (steadyMs() >= nextReconcile) {
			reconcile();
			if (freeArchived_)
				freeArchived(minFreeMb_);
			nextReconcile = steadyMs() + 30'000;
		}
		std::string id;
		bool resend = false;
		{
			std::unique_lock lock(mutex_);
			const int64_t now = steadyMs();
			if (now >= retryAtMs_)
				for (const auto &[sid, r] : queue_)
					if ((r.state == ArchiveState::Queued
						|| r.state == ArchiveState::Failed)
					    && !r.freed) {
						id = sid;
						resend = r.resend;
						break;
					}
			if (id.empty()) {
				const int64_t waitMs = now < retryAtMs_
				    ? std::min<int64_t>(retryAtMs_ - now, 30'000)
				    : 30'000;
				cv_.wait_for(lock, std::chrono::milliseconds(waitMs),
				    [this] { return stop_ || woken_; });
				if (woken_)
					nextReconcile = 0;
				woken_ = false;
				continue;
			}
			current_ = id;
			queue_[id].state = ArchiveState::Sending;
			queue_[id].reason.clear();
			(void)persistLocked();
		}
		logger()->info("{} sending to {}", id, remoteJoin(config_.remote, id));
		std::vector<std::string> payload;
		std::map<std::string, std::string> expected;
		uint64_t bytes = 0;
		Status st = prepareBag(id, payload, expected, bytes);
		if (st.ok()) {
			std::lock_guard lock(mutex_);
			queue_[id].bytes = bytes;
		}
		if (st.ok())
			st = sendBag(id, payload, resend);
		if (st.ok())
			st = verifyBag(id, expected);
		std::unique_lock lock(mutex_);
		current_.clear();
		progress_ = nullptr;
		ArchiveRecord &r = queue_[id];
		if (stop_ && !st.ok()) {
			r.state = ArchiveState::Queued; // the next start sends it again
			(void)persistLocked();
			break;
		}
		if (st.ok()) {
			/* Verified: from here on it is archived, and never sent again. */
			r.state = ArchiveState::Archived;
			r.archivedAt = isoNow();
			r.resend = false;
			r.reason.clear();
			/* Its record was edited while it was sent: the new one goes too. */
			const bool again = changedWhileSending_.erase(id) > 0;
			if (again)
				r.state = ArchiveState::Queued;
			(void)persistLocked();
			logger()->info(
			    "{} archived: {} bytes, every SHA-256 read back from {} matches", id,
			    bytes, remoteJoin(config_.remote, id));
			backoffS_ = 0;
			retryAtMs_ = 0;
			lock.unlock();
			std::error_code ec;
			fs::remove_all(dir_ / "bags" / id, ec);
			if (freeArchived_)
				freeArchived(minFreeMb_);
			continue;
		}
		r.state = ArchiveState::Failed;
		r.reason = st.message();
		r.attempts += 1;
		r.resend = r.resend || st.message().rfind("read back:", 0) == 0;
		backoffS_ = backoffS_ == 0 ? config_.retryMinS
					   : std::min(config_.retryMaxS, backoffS_ * 2);
		retryAtMs_ = steadyMs() + int64_t(backoffS_) * 1000;
		(void)persistLocked();
		logger()->warn("{} not archived (attempt {}): {}; next attempt in {} s", id,
		    r.attempts, r.reason, backoffS_);
	}
}

void ArchiveSync::recordChanged(const std::string &id)
{
	{
		std::lock_guard lock(mutex_);
		auto it = queue_.find(id);
		if (it == queue_.end())
			return; // reconcile queues it with its new record
		if (current_ == id) {
			changedWhileSending_.insert(id);
			return;
		}
		it->second.state = ArchiveState::Queued;
		it->second.archivedAt.clear();
		std::error_code ec;
		fs::remove_all(dir_ / "bags" / id, ec); // planned again, with the new tag files
		(void)persistLocked();
		logger()->info("{} queued again: its record was edited", id);
	}
	wake();
}

int ArchiveSync::freeArchived(int64_t minFreeMb)
{
	int removed = 0;
	while (store_.freeMb() < minFreeMb) {
		std::string id;
		{
			std::lock_guard lock(mutex_);
			for (const auto &[sid, r] : queue_) // oldest first: ids are their UTC times
				if (r.state == ArchiveState::Archived && !r.freed) {
					id = sid;
					break;
				}
		}
		if (id.empty())
			break;
		const Status st = store_.remove(id);
		std::lock_guard lock(mutex_);
		queue_[id].freed = true;
		(void)persistLocked();
		if (!st.ok() && st.code() != StatusCode::NotFound) {
			logger()->error("{}: cannot free its space: {}", id, st.message());
			break;
		}
		logger()->info("{} removed from the station to free space ([storage] "
			       "free_archived): archived {}",
		    id, queue_[id].archivedAt);
		++removed;
	}
	return removed;
}

json ArchiveSync::stateOf(const std::string &id) const
{
	std::lock_guard lock(mutex_);
	auto it = queue_.find(id);
	if (it == queue_.end())
		return nullptr;
	const ArchiveRecord &r = it->second;
	json j {{"state", archiveStateName(r.state)}, {"attempts", r.attempts}};
	if (!r.reason.empty())
		j["reason"] = r.reason;
	if (!r.archivedAt.empty())
		j["archived_at"] = r.archivedAt;
	if (r.state == ArchiveState::Sending && id == current_ && !progress_.is_null())
		j["progress"] = progress_;
	if (r.state == ArchiveState::Failed) {
		const int64_t left = retryAtMs_ - steadyMs();
		j["retry_in_s"] = left > 0 ? (left + 999) / 1000 : 0;
	}
	return j;
}

json ArchiveSync::status() const
{
	std::lock_guard lock(mutex_);
	int counts[4] = {0, 0, 0, 0};
	for (const auto &[id, r] : queue_)
		counts[int(r.state)] += 1;
	return {{"remote", config_.remote}, {"queued", counts[int(ArchiveState::Queued)]},
	    {"sending", counts[int(ArchiveState::Sending)]},
	    {"archived", counts[int(ArchiveState::Archived)]},
	    {"failed", counts[int(ArchiveState::Failed)]},
	    {"current", current_.empty() ? json(nullptr) : json(current_)},
	    {"progress", progress_}};
}

} // namespace relicscan::station
