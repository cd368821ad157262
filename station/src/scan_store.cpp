#include "scan_store.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fcntl.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <archive.h>
#include <archive_entry.h>
#include <openssl/evp.h>

#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/log.h"

namespace relicscan::station {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

auto logger()
{
	return log::category("store");
}

constexpr size_t kReadBlock = size_t(1) << 16;
constexpr uint64_t kMaxManifest = uint64_t(16) << 20;

Status ioError(const std::string &what, const fs::path &p, int err)
{
	return {StatusCode::IoError, what + " " + p.string() + ": " + std::strerror(err)};
}

Status notFound(const std::string &what)
{
	return {StatusCode::NotFound, what};
}

bool digits(std::string_view s, size_t from, size_t n, int &value)
{
	value = 0;
	for (size_t i = from; i < from + n; ++i) {
		if (s[i] < '0' || s[i] > '9')
			return false;
		value = value * 10 + (s[i] - '0');
	}
	return true;
}

bool lowerOrDigit(char c)
{
	return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9');
}

/* A folder name inside a staged scan: [a-z0-9_]+ (the render ids live in renders/ only). */
bool isValidFolderName(std::string_view name)
{
	if (name.empty() || name.size() > 64)
		return false;
	return std::all_of(name.begin(), name.end(), [](char c) { return lowerOrDigit(c) || c == '_'; });
}

/* A relative name as the manifest lists it: folders '/' a file name, each part valid. */
bool isValidRelativeName(std::string_view name)
{
	if (name.empty() || name.size() > 512)
		return false;
	size_t start = 0;
	while (true) {
		const size_t slash = name.find('/', start);
		if (slash == std::string_view::npos)
			return isValidFileName(name.substr(start));
		if (!isValidFolderName(name.substr(start, slash - start)))
			return false;
		start = slash + 1;
	}
}

/* lstat: a folder that is not a symlink. */
bool isRealDir(const fs::path &p)
{
	struct stat st;
	return ::lstat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

/* mkdir 0750 unless it is there (as a real folder). */
Status makeFolder(const fs::path &p)
{
	if (::mkdir(p.c_str(), 0750) == 0)
		return {};
	if (errno != EEXIST)
		return ioError("cannot create folder", p, errno);
	if (!isRealDir(p))
		return {StatusCode::IoError, p.string() + " exists and is not a folder"};
	return {};
}

Status makeFolders(const fs::path &p)
{
	if (p.empty() || isRealDir(p))
		return {};
	if (Status s = makeFolders(p.parent_path()); !s.ok())
		return s;
	return makeFolder(p);
}

/* Hashes an open file from its start; size is what was read. */
/* Lower-case hex of a digest. */
std::string hexOf(const unsigned char *md, unsigned len)
{
	static const char kDigits[] = "0123456789abcdef";
	std::string hex(2 * len, '0');
	for (unsigned i = 0; i < len; ++i) {
		hex[2 * i] = kDigits[md[i] >> 4];
		hex[2 * i + 1] = kDigits[md[i] & 15];
	}
	return hex;
}

Status sha256Fd(int fd, const fs::path &path, std::string &hex, uint64_t &size)
{
	EVP_MD_CTX *ctx = EVP_MD_CTX_new();
	if (!ctx || EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr) != 1) {
		EVP_MD_CTX_free(ctx);
		return {StatusCode::Internal, "cannot start SHA-256 of " + path.string()};
	}
	std::vector<unsigned char> buf(kReadBlock);
	size = 0;
	Status status;
	while (true) {
		const ssize_t n = ::read(fd, buf.data(), buf.size());
		if (n < 0 && errno == EINTR)
			continue;
		if (n < 0) {
			status = ioError("cannot read", path, errno);
			break;
		}
		if (n == 0)
			break;
		EVP_DigestUpdate(ctx, buf.data(), size_t(n));
		size += uint64_t(n);
	}
	unsigned char md[EVP_MAX_MD_SIZE];
	unsigned len = 0;
	if (status.ok() && EVP_DigestFinal_ex(ctx, md, &len) != 1)
		status = {StatusCode::Internal, "cannot finish SHA-256 of " + path.string()};
	EVP_MD_CTX_free(ctx);
	if (!status.ok())
		return status;
	hex = hexOf(md, len);
	return {};
}

/* Reads a small regular file (not through a symlink). */
Status readSmallFile(const fs::path &p, std::string &out, uint64_t limit)
{
	const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
	if (fd < 0) {
		const int err = errno;
		if (err == ENOENT || err == ELOOP || err == ENOTDIR)
			return notFound(p.string() + ": no such file");
		return ioError("cannot read", p, err);
	}
	struct stat st;
	if (::fstat(fd, &st) < 0 || !S_ISREG(st.st_mode) || uint64_t(st.st_size) > limit) {
		::close(fd);
		return {StatusCode::BadInput, p.string() + " is not a regular file of at most " +
						      std::to_string(limit >> 20) + " MiB"};
	}
	out.resize(size_t(st.st_size));
	size_t got = 0;
	while (got < out.size()) {
		const ssize_t n = ::read(fd, out.data() + got, out.size() - got);
		if (n < 0 && errno == EINTR)
			continue;
		if (n <= 0)
			break;
		got += size_t(n);
	}
	::close(fd);
	out.resize(got);
	return {};
}

Status readJson(const fs::path &p, json &doc)
{
	std::string text;
	if (Status s = readSmallFile(p, text, kMaxManifest); !s.ok())
		return s;
	doc = json::parse(text, nullptr, false);
	if (doc.is_discarded() || !doc.is_object())
		return {StatusCode::BadInput, p.string() + " is not a JSON object"};
	return {};
}

/* Writes a new file (it must not exist), fsyncs it. */
Status writeNewFile(const fs::path &p, std::string_view data)
{
	const int fd = ::open(p.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC | O_NOFOLLOW, 0640);
	if (fd < 0)
		return ioError("cannot create", p, errno);
	Status s;
	size_t done = 0;
	while (done < data.size()) {
		const ssize_t n = ::write(fd, data.data() + done, data.size() - done);
		if (n < 0 && errno == EINTR)
			continue;
		if (n < 0) {
			s = ioError("cannot write", p, errno);
			break;
		}
		done += size_t(n);
	}
	if (s.ok() && ::fsync(fd) < 0)
		s = ioError("cannot fsync", p, errno);
	if (::close(fd) < 0 && s.ok())
		s = ioError("cannot close", p, errno);
	if (!s.ok())
		::unlink(p.c_str());
	return s;
}

/* Every file below root (relative names with '/'), sorted; folders listed too. Symlinks and
 * other non-regular entries are refused. */
Status walk(const fs::path &root, const std::string &prefix, std::vector<std::string> &files,
	    std::vector<std::string> &folders)
{
	std::error_code ec;
	fs::directory_iterator it(root / prefix, ec), end;
	if (ec)
		return {StatusCode::IoError, "cannot list " + (root / prefix).string() + ": " + ec.message()};
	std::vector<std::string> names;
	for (; it != end; it.increment(ec))
		names.push_back(it->path().filename().string());
	if (ec)
		return {StatusCode::IoError, "cannot list " + (root / prefix).string() + ": " + ec.message()};
	std::sort(names.begin(), names.end());
	for (const auto &n : names) {
		const std::string rel = prefix.empty() ? n : prefix + "/" + n;
		struct stat st;
		if (::lstat((root / rel).c_str(), &st) < 0)
			return ioError("cannot stat", root / rel, errno);
		if (S_ISDIR(st.st_mode)) {
			folders.push_back(rel);
			if (Status s = walk(root, rel, files, folders); !s.ok())
				return s;
		} else if (S_ISREG(st.st_mode)) {
			files.push_back(rel);
		} else {
			return {StatusCode::InvalidArgument, (root / rel).string() + " is not a regular file or folder"};
		}
	}
	return {};
}

std::string utcStamp(time_t t)
{
	struct tm tm;
	gmtime_r(&t, &tm);
	char buf[32];
	std::strftime(buf, sizeof buf, "%Y%m%d-%H%M%S", &tm);
	return buf;
}

/* The first NN (after the last one handed out for this base) for which taken() is false. */
std::string nextId(const std::string &base, std::string &lastBase, int &lastNn,
		   const std::function<bool(const std::string &)> &taken)
{
	int from = base == lastBase ? lastNn + 1 : 0;
	for (int nn = from; nn < 100; ++nn) {
		char suffix[16];
		std::snprintf(suffix, sizeof suffix, "%02d", nn % 100);
		std::string id = base + "-" + suffix;
		if (!taken(id)) {
			lastBase = base;
			lastNn = nn;
			return id;
		}
	}
	return {};
}

/* A stored file checked against its manifest entry. */
StoredFile resolve(const fs::path &folder, const json &manifest, std::string_view name)
{
	StoredFile f;
	const std::string n(name);
	auto missing = [&](const std::string &why) {
		f.status = notFound(why);
		f.path.clear();
		return f;
	};
	const json *files = manifest.contains("files") ? &manifest["files"] : nullptr;
	if (!files || !files->is_object() || !files->contains(n))
		return missing(n + " is not in the manifest");
	const json &entry = (*files)[n];
	if (!entry.is_object() || !entry.contains("sha256") || !entry["sha256"].is_string() || !entry.contains("size") ||
	    !entry["size"].is_number_unsigned())
		return missing(n + ": the manifest's entry is malformed");
	f.path = folder / n;
	struct stat st;
	if (::lstat(f.path.c_str(), &st) < 0 || !S_ISREG(st.st_mode))
		return missing(n + " is not a regular file in its folder");
	/* A second link is a file that also lives elsewhere (a hard link made into the state dir
	 * to serve a file from outside it): not served. */
	if (st.st_nlink != 1) {
		logger()->error("{}: {} links, not served (a stored file has one)", f.path.string(), st.st_nlink);
		return missing(n + " is not a file of this scan's alone (it has other links)");
	}
	/* The folder is not a symlink and the name has no '/': it can only be inside; checked
	 * again on the resolved path in case an upper folder moved. */
	std::error_code ec;
	const fs::path real = fs::canonical(f.path, ec);
	const fs::path realFolder = fs::canonical(folder, ec);
	if (ec || real.parent_path() != realFolder)
		return missing(n + " resolves outside its folder");
	f.size = uint64_t(st.st_size);
	if (f.size != entry["size"].get<uint64_t>()) {
		logger()->error("{}: size {} differs from its manifest's {}", f.path.string(), f.size,
				entry["size"].get<uint64_t>());
		f.status = {StatusCode::IoError, n + " does not match its manifest (size)"};
		f.path.clear();
		return f;
	}
	f.sha256 = entry["sha256"].get<std::string>();
	f.contentType = contentTypeFor(name);
	return f;
}

/* Every file of a manifest against the disk; appends mismatches to bad. */
Status verifyFolder(const fs::path &folder, const json &manifest, const std::string &label,
		    std::vector<std::string> &bad)
{
	if (!manifest.contains("files") || !manifest["files"].is_object())
		return {StatusCode::BadInput, label + ": the manifest has no files"};
	for (const auto &[name, entry] : manifest["files"].items()) {
		if (!isValidRelativeName(name) || !entry.is_object() || !entry.contains("sha256") ||
		    !entry.contains("size")) {
			bad.push_back(label + "/" + name + " (malformed entry)");
			continue;
		}
		const fs::path p = folder / name;
		const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
		if (fd < 0) {
			bad.push_back(label + "/" + name + " (" + std::strerror(errno) + ")");
			continue;
		}
		struct stat st;
		std::string hex;
		uint64_t size = 0;
		Status s;
		if (::fstat(fd, &st) < 0 || !S_ISREG(st.st_mode))
			s = {StatusCode::IoError, "not a regular file"};
		else
			s = sha256Fd(fd, p, hex, size);
		::close(fd);
		if (!s.ok())
			bad.push_back(label + "/" + name + " (" + s.message() + ")");
		else if (entry["size"] != size)
			bad.push_back(label + "/" + name + " (size " + std::to_string(size) + ", manifest " +
				      entry["size"].dump() + ")");
		else if (entry["sha256"] != hex)
			bad.push_back(label + "/" + name + " (sha256 differs)");
	}
	return {};
}

/* Removes a folder and everything in it (symlinks are removed, never followed). */
void removeTree(const fs::path &p)
{
	std::error_code ec;
	fs::remove_all(p, ec);
	if (ec)
		logger()->error("cannot remove {}: {}", p.string(), ec.message());
}

struct ArchiveSink {
	const std::function<bool(const char *, size_t)> *sink;
	bool stopped = false;
};

la_ssize_t archiveWrite(struct archive *a, void *client, const void *buffer, size_t length)
{
	auto *s = static_cast<ArchiveSink *>(client);
	if (s->stopped || !(*s->sink)(static_cast<const char *>(buffer), length)) {
		s->stopped = true;
		archive_set_error(a, ECONNRESET, "the receiver stopped");
		return -1;
	}
	return la_ssize_t(length);
}

int archiveClose(struct archive *, void *)
{
	return ARCHIVE_OK;
}

} // namespace

bool isValidScanId(std::string_view id)
{
	if (id.size() != 18 || id[8] != '-' || id[15] != '-')
		return false;
	int year, month, day, hour, minute, second, nn;
	if (!digits(id, 0, 4, year) || !digits(id, 4, 2, month) || !digits(id, 6, 2, day) ||
	    !digits(id, 9, 2, hour) || !digits(id, 11, 2, minute) || !digits(id, 13, 2, second) ||
	    !digits(id, 16, 2, nn))
		return false;
	if (year < 1970 || month < 1 || month > 12 || day < 1 || hour > 23 || minute > 59 || second > 59)
		return false;
	static const int kDays[] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
	const bool leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
	const int days = kDays[month - 1] + (month == 2 && leap ? 1 : 0);
	return day <= days;
}

bool isValidRenderId(std::string_view id)
{
	return id.size() == 20 && id[0] == 'r' && id[1] == '-' && isValidScanId(id.substr(2));
}

bool isValidFileName(std::string_view name)
{
	if (name.empty() || name.size() > 64)
		return false;
	size_t i = 0;
	while (i < name.size() && (lowerOrDigit(name[i]) || name[i] == '_'))
		++i;
	if (i == 0 || i == name.size())
		return false; // no stem, or no extension
	while (i < name.size()) {
		if (name[i] != '.')
			return false;
		const size_t start = ++i;
		while (i < name.size() && lowerOrDigit(name[i]))
			++i;
		if (i == start)
			return false; // an empty extension: "a..png", "a."
	}
	return true;
}

const char *contentTypeFor(std::string_view name)
{
	auto endsWith = [&](std::string_view ext) {
		return name.size() >= ext.size() && name.substr(name.size() - ext.size()) == ext;
	};
	if (endsWith(".png"))
		return "image/png";
	if (endsWith(".json"))
		return "application/json";
	if (endsWith(".yml") || endsWith(".yaml"))
		return "application/x-yaml";
	return "application/octet-stream";
}

std::string sha256Text(std::string_view text, Status &status)
{
	unsigned char md[EVP_MAX_MD_SIZE];
	unsigned len = 0;
	if (EVP_Digest(text.data(), text.size(), md, &len, EVP_sha256(), nullptr) != 1) {
		status = {StatusCode::Internal, "cannot compute a SHA-256"};
		return {};
	}
	return hexOf(md, len);
}

std::string sha256File(const fs::path &path, Status &status)
{
	const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
	if (fd < 0) {
		status = ioError("cannot open", path, errno);
		return {};
	}
	std::string hex;
	uint64_t size = 0;
	status = sha256Fd(fd, path, hex, size);
	::close(fd);
	return status.ok() ? hex : std::string();
}

/* ---- StagedScan ---- */

StagedScan::~StagedScan()
{
	if (!committed_ && !path_.empty()) {
		removeTree(path_);
		logger()->info("discarded {} (not committed)", path_.filename().string());
	}
}

Status StagedScan::commit(json manifest, json *written)
{
	if (committed_)
		return {StatusCode::Internal, id_ + " is committed already"};
	if (manifest.is_null())
		manifest = json::object();
	if (!manifest.is_object())
		return {StatusCode::InvalidArgument, id_ + ": the manifest must be a JSON object"};
	std::vector<std::string> files, folders;
	if (Status s = walk(path_, "", files, folders); !s.ok())
		return s;

	/* Every file hashed and fsynced (the writers may have only started the write-back). */
	json list = json::object();
	for (const auto &rel : files) {
		if (rel == "manifest.json")
			continue;
		if (!isValidRelativeName(rel))
			return {StatusCode::InvalidArgument,
				id_ + ": file name '" + rel + "' does not match [a-z0-9_]+(.[a-z0-9]+)+"};
		const fs::path p = path_ / rel;
		const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
		if (fd < 0)
			return ioError("cannot open", p, errno);
		std::string hex;
		uint64_t size = 0;
		Status s = sha256Fd(fd, p, hex, size);
		if (s.ok() && ::fsync(fd) < 0)
			s = ioError("cannot fsync", p, errno);
		::close(fd);
		if (!s.ok())
			return s;
		list[rel] = {{"size", size}, {"sha256", hex}};
	}
	for (const auto &rel : folders)
		if (!isValidFolderName(fs::path(rel).filename().string()))
			return {StatusCode::InvalidArgument, id_ + ": folder name '" + rel + "' does not match [a-z0-9_]+"};
	manifest["files"] = std::move(list);

	const fs::path manifestPath = path_ / "manifest.json";
	::unlink(manifestPath.c_str());
	if (Status s = writeNewFile(manifestPath, manifest.dump(2) + "\n"); !s.ok())
		return s;
	/* Deepest folders first, then the staged folder and .incoming. */
	for (auto it = folders.rbegin(); it != folders.rend(); ++it)
		if (Status s = fsyncPath(path_ / *it); !s.ok())
			return s;
	if (Status s = fsyncPath(path_); !s.ok())
		return s;
	const fs::path incoming = path_.parent_path();
	if (Status s = fsyncPath(incoming); !s.ok())
		return s;

	/* A render's renders/ folder is made (and made durable) before it receives the render. */
	const fs::path parent = target_.parent_path();
	if (!isRealDir(parent)) {
		if (::mkdir(parent.c_str(), 0750) < 0 && errno != EEXIST)
			return ioError("cannot create folder", parent, errno);
		if (!isRealDir(parent))
			return {StatusCode::IoError, parent.string() + " is not a folder"};
		if (Status s = fsyncPath(parent.parent_path()); !s.ok())
			return s;
	}
	if (::renameat2(AT_FDCWD, path_.c_str(), AT_FDCWD, target_.c_str(), RENAME_NOREPLACE) < 0) {
		const int err = errno;
		if (err == EEXIST)
			return {StatusCode::Internal, target_.string() + " exists already"};
		return ioError("cannot rename into", target_, err);
	}
	committed_ = true;
	if (Status s = fsyncPath(parent); !s.ok())
		return s;
	if (Status s = fsyncPath(incoming); !s.ok())
		return s;
	logger()->info("stored {} ({} files)", target_.lexically_relative(parent.parent_path()).string(),
		       manifest["files"].size());
	if (written)
		*written = std::move(manifest);
	return {};
}

/* ---- ScanStore ---- */

Status ScanStore::open(const fs::path &stateDir)
{
	if (stateDir.empty())
		return {StatusCode::InvalidArgument, "no state folder given"};
	stateDir_ = fs::absolute(stateDir).lexically_normal();
	if (stateDir_.filename().empty())
		stateDir_ = stateDir_.parent_path();
	scans_ = stateDir_ / "scans";
	incoming_ = stateDir_ / ".incoming";
	trash_ = stateDir_ / ".trash";
	calibration_ = stateDir_ / "calibration";
	removed_.clear();
	if (Status s = makeFolders(stateDir_); !s.ok())
		return s;
	for (const fs::path &p : {scans_, incoming_, trash_, calibration_})
		if (Status s = makeFolder(p); !s.ok())
			return s;
	for (const fs::path &p : {incoming_, trash_}) {
		std::error_code ec;
		std::vector<fs::path> entries;
		for (fs::directory_iterator it(p, ec), end; !ec && it != end; it.increment(ec))
			entries.push_back(it->path());
		if (ec)
			return {StatusCode::IoError, "cannot list " + p.string() + ": " + ec.message()};
		std::sort(entries.begin(), entries.end());
		for (const auto &e : entries) {
			const std::string name = p.filename().string() + "/" + e.filename().string();
			if (p == incoming_)
				logger()->warn("removing {}: an unfinished scan (interrupted)", name);
			else
				logger()->info("removing {}: a deletion that was interrupted", name);
			removeTree(e);
			removed_.push_back(name);
		}
		if (!entries.empty())
			if (Status s = fsyncPath(p); !s.ok())
				return s;
	}
	/* An interrupted installCalibration's temporary files. */
	std::error_code ec;
	for (fs::directory_iterator it(calibration_, ec), end; !ec && it != end; it.increment(ec)) {
		const std::string n = it->path().filename().string();
		if (n.find(".tmp-") != std::string::npos) {
			logger()->warn("removing calibration/{}: an interrupted calibration install", n);
			::unlink(it->path().c_str());
			removed_.push_back("calibration/" + n);
		}
	}
	if (Status s = fsyncPath(stateDir_); !s.ok())
		return s;
	/* What list() will skip, said once here rather than at every listing. */
	for (fs::directory_iterator it(scans_, ec), end; !ec && it != end; it.increment(ec)) {
		const std::string n = it->path().filename().string();
		json m;
		if (!isValidScanId(n) || !isRealDir(it->path()))
			logger()->warn("scans/{}: not a scan folder (ignored)", n);
		else if (Status s = readManifest(n, m); !s.ok())
			logger()->warn("scans/{}: ignored: {}", n, s.message());
	}
	return {};
}

std::string ScanStore::newScanId()
{
	std::lock_guard lock(idMutex_);
	const std::string base = utcStamp(::time(nullptr));
	std::string id = nextId(base, lastIdBase_, lastIdNn_, [&](const std::string &candidate) {
		struct stat st;
		return ::lstat((scans_ / candidate).c_str(), &st) == 0 ||
		       ::lstat((incoming_ / candidate).c_str(), &st) == 0;
	});
	if (id.empty())
		logger()->error("no scan id left for {} (100 in one second)", base);
	return id;
}

Status ScanStore::beginScan(const std::string &id, std::unique_ptr<StagedScan> &out)
{
	if (!isValidScanId(id))
		return {StatusCode::InvalidArgument, "'" + id + "' is not a scan id (YYYYMMDD-HHMMSS-NN)"};
	if (stateDir_.empty())
		return {StatusCode::Internal, "the scan store is not open"};
	struct stat st;
	if (::lstat((scans_ / id).c_str(), &st) == 0)
		return {StatusCode::Internal, "scan " + id + " exists already"};
	const fs::path staging = incoming_ / id;
	if (::mkdir(staging.c_str(), 0750) < 0) {
		if (errno == EEXIST)
			return {StatusCode::Internal, "scan " + id + " is being written already"};
		return ioError("cannot create", staging, errno);
	}
	std::unique_ptr<StagedScan> s(new StagedScan);
	s->path_ = staging;
	s->target_ = scans_ / id;
	s->id_ = id;
	out = std::move(s);
	return {};
}

Status ScanStore::beginRender(const std::string &scanId, std::unique_ptr<StagedScan> &out)
{
	if (!exists(scanId))
		return notFound("no scan '" + scanId + "'");
	const fs::path renders = scans_ / scanId / "renders";
	std::string rid;
	{
		std::lock_guard lock(idMutex_);
		const std::string base = "r-" + utcStamp(::time(nullptr));
		if (lastRenderScan_ != scanId) {
			lastRenderScan_ = scanId;
			lastRenderBase_.clear();
		}
		rid = nextId(base, lastRenderBase_, lastRenderNn_, [&](const std::string &candidate) {
			struct stat st;
			return ::lstat((renders / candidate).c_str(), &st) == 0 ||
			       ::lstat((incoming_ / (scanId + "-" + candidate)).c_str(), &st) == 0;
		});
	}
	if (rid.empty())
		return {StatusCode::Internal, "no render id left this second for " + scanId};
	const fs::path staging = incoming_ / (scanId + "-" + rid);
	if (::mkdir(staging.c_str(), 0750) < 0)
		return ioError("cannot create", staging, errno);
	std::unique_ptr<StagedScan> s(new StagedScan);
	s->path_ = staging;
	s->target_ = renders / rid;
	s->id_ = rid;
	out = std::move(s);
	return {};
}

std::vector<ScanSummary> ScanStore::list() const
{
	std::vector<ScanSummary> out;
	std::error_code ec;
	std::vector<std::string> ids;
	for (fs::directory_iterator it(scans_, ec), end; !ec && it != end; it.increment(ec)) {
		const std::string n = it->path().filename().string();
		if (isValidScanId(n) && isRealDir(it->path()))
			ids.push_back(n);
		else
			logger()->debug("scans/{}: not a scan folder, skipped", n);
	}
	std::sort(ids.rbegin(), ids.rend());
	for (const auto &id : ids) {
		json m;
		if (Status s = readManifest(id, m); !s.ok()) {
			logger()->debug("scans/{}: skipped: {}", id, s.message());
			continue;
		}
		ScanSummary sum;
		sum.id = id;
		sum.status = m.value("status", "");
		if (m.contains("started") && m["started"].is_string())
			sum.started = m["started"].get<std::string>();
		if (m.contains("points") && m["points"].is_object() && m["points"].contains("final") &&
		    m["points"]["final"].is_number_unsigned())
			sum.points = m["points"]["final"].get<uint64_t>();
		sum.hasUnfolded = m.contains("files") && m["files"].is_object() && m["files"].contains("unfolded.png");
		if (m.contains("unfold") && m["unfold"].is_object() && m["unfold"].contains("sherd") &&
		    m["unfold"]["sherd"].is_object()) {
			const json &sh = m["unfold"]["sherd"];
			sum.sherd = json::object();
			for (const char *k : {"arc_deg", "rim_diameter_mm", "rim_diameter_sd_mm", "rim_eve"})
				if (sh.contains(k) && sh[k].is_number())
					sum.sherd[k] = sh[k];
		}
		out.push_back(std::move(sum));
	}
	return out;
}

bool ScanStore::exists(std::string_view id) const
{
	return isValidScanId(id) && !scans_.empty() && isRealDir(scans_ / id);
}

Status ScanStore::readManifest(std::string_view id, json &manifest) const
{
	if (!exists(id))
		return notFound("no scan '" + std::string(id) + "'");
	return readJson(scans_ / id / "manifest.json", manifest);
}

Status ScanStore::readRenderManifest(std::string_view id, std::string_view rid, json &manifest) const
{
	if (!exists(id) || !isValidRenderId(rid) || !isRealDir(scans_ / id / "renders") ||
	    !isRealDir(scans_ / id / "renders" / rid))
		return notFound("no render '" + std::string(rid) + "' of scan '" + std::string(id) + "'");
	return readJson(scans_ / id / "renders" / rid / "manifest.json", manifest);
}

fs::path ScanStore::scanDir(std::string_view id) const
{
	if (!isValidScanId(id) || scans_.empty())
		return {};
	return scans_ / id;
}

StoredFile ScanStore::file(std::string_view id, std::string_view name) const
{
	StoredFile f;
	if (!isValidScanId(id) || !isValidFileName(name)) {
		f.status = notFound("no such file");
		return f;
	}
	json m;
	if (Status s = readManifest(id, m); !s.ok()) {
		f.status = s.code() == StatusCode::NotFound ? s : Status{StatusCode::IoError, s.message()};
		return f;
	}
	return resolve(scans_ / id, m, name);
}

StoredFile ScanStore::renderFile(std::string_view id, std::string_view rid, std::string_view name) const
{
	StoredFile f;
	if (!isValidScanId(id) || !isValidRenderId(rid) || !isValidFileName(name)) {
		f.status = notFound("no such file");
		return f;
	}
	json m;
	if (Status s = readRenderManifest(id, rid, m); !s.ok()) {
		f.status = s.code() == StatusCode::NotFound ? s : Status{StatusCode::IoError, s.message()};
		return f;
	}
	return resolve(scans_ / id / "renders" / rid, m, name);
}

Status ScanStore::writeArchive(std::string_view id, const std::function<bool(const char *, size_t)> &sink,
			       const BagPlan *bag) const
{
	if (!exists(id))
		return notFound("no scan '" + std::string(id) + "'");
	const fs::path root = scans_ / id;
	std::vector<std::string> files, folders;
	if (Status s = walk(root, "", files, folders); !s.ok())
		return s;
	/* The manifest first: a reader of the stream learns what follows. */
	std::stable_partition(files.begin(), files.end(), [](const std::string &n) { return n == "manifest.json"; });
	/* As a BagIt package (bagit.h): the tag files first, the scan's files under data/ (the
	 * plan's payload, which must still be the folder's). */
	const std::string payloadPrefix = bag ? "data/" : "";
	if (bag) {
		if (!bag->status.ok())
			return bag->status;
		std::vector<std::string> planned;
		for (const BagFile &f : bag->payload)
			planned.push_back(f.path);
		std::vector<std::string> now = files;
		std::sort(now.begin(), now.end());
		if (now != planned)
			return {StatusCode::IoError, "scan " + std::string(id) + " changed while bagged"};
		for (auto &f : folders)
			f = payloadPrefix + f;
		folders.insert(folders.begin(), "data");
	}

	ArchiveSink ctx{&sink};
	struct archive *a = archive_write_new();
	if (!a)
		return {StatusCode::Internal, "archive_write_new failed"};
	archive_write_set_format_pax_restricted(a);
	archive_write_set_bytes_in_last_block(a, 1); // no padding of the last block beyond the tar's own
	Status status;
	if (archive_write_open(a, &ctx, nullptr, archiveWrite, archiveClose) != ARCHIVE_OK)
		status = {StatusCode::Internal, std::string("archive: ") + archive_error_string(a)};
	archive_entry *entry = archive_entry_new();
	auto header = [&](const std::string &rel, const struct stat &st, bool folder) {
		archive_entry_clear(entry);
		archive_entry_set_pathname(entry, (std::string(id) + (rel.empty() ? "" : "/" + rel)).c_str());
		archive_entry_set_filetype(entry, folder ? AE_IFDIR : AE_IFREG);
		archive_entry_set_perm(entry, folder ? 0755 : 0644);
		archive_entry_set_size(entry, folder ? 0 : st.st_size);
		archive_entry_set_mtime(entry, st.st_mtim.tv_sec, st.st_mtim.tv_nsec);
		if (archive_write_header(a, entry) != ARCHIVE_OK)
			return Status{StatusCode::IoError, std::string("archive: ") + archive_error_string(a)};
		return Status{};
	};
	std::vector<std::string> dirs = {""};
	dirs.insert(dirs.end(), folders.begin(), folders.end());
	for (const auto &d : dirs) {
		struct stat st;
		if (!status.ok())
			break;
		const std::string onDisk = bag ? (d == "data" ? "" : d.substr(std::min(d.size(), payloadPrefix.size()))) : d;
		if (::lstat((root / onDisk).c_str(), &st) < 0) {
			status = ioError("cannot stat", root / onDisk, errno);
			break;
		}
		status = header(d, st, true);
	}
	if (bag) {
		/* The tag files, from memory, dated now. */
		struct stat now {};
		::lstat(root.c_str(), &now);
		for (const auto &[name, text] : bag->tags) {
			if (!status.ok())
				break;
			struct stat st = now;
			st.st_size = static_cast<off_t>(text.size());
			status = header(name, st, false);
			if (status.ok() && archive_write_data(a, text.data(), text.size()) != static_cast<la_ssize_t>(text.size()))
				status = {StatusCode::IoError, std::string("archive: ") + archive_error_string(a)};
		}
	}
	std::vector<char> buf(kReadBlock);
	for (const auto &rel : files) {
		if (!status.ok())
			break;
		const fs::path p = root / rel;
		const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
		struct stat st;
		if (fd < 0 || ::fstat(fd, &st) < 0 || !S_ISREG(st.st_mode)) {
			status = ioError("cannot read", p, errno ? errno : EINVAL);
			if (fd >= 0)
				::close(fd);
			break;
		}
		status = header(payloadPrefix + rel, st, false);
		int64_t left = st.st_size;
		while (status.ok() && left > 0) {
			const ssize_t n = ::read(fd, buf.data(), size_t(std::min<int64_t>(left, int64_t(buf.size()))));
			if (n < 0 && errno == EINTR)
				continue;
			if (n <= 0) {
				status = {StatusCode::IoError, p.string() + " became shorter while archived"};
				break;
			}
			if (archive_write_data(a, buf.data(), size_t(n)) != n)
				status = {StatusCode::IoError, std::string("archive: ") + archive_error_string(a)};
			left -= n;
		}
		::close(fd);
	}
	archive_entry_free(entry);
	if (status.ok() && archive_write_close(a) != ARCHIVE_OK)
		status = {StatusCode::IoError, std::string("archive: ") + archive_error_string(a)};
	archive_write_free(a);
	if (ctx.stopped)
		return {StatusCode::IoError, "archive of " + std::string(id) + ": the receiver stopped"};
	return status;
}

Status ScanStore::remove(std::string_view id)
{
	if (!exists(id))
		return notFound("no scan '" + std::string(id) + "'");
	fs::path dest = trash_ / std::string(id);
	for (int k = 1; ::access(dest.c_str(), F_OK) == 0; ++k)
		dest = trash_ / (std::string(id) + "-" + std::to_string(k));
	const fs::path src = scans_ / id;
	if (::renameat2(AT_FDCWD, src.c_str(), AT_FDCWD, dest.c_str(), RENAME_NOREPLACE) < 0)
		return ioError("cannot move to .trash:", src, errno);
	if (Status s = fsyncPath(scans_); !s.ok())
		return s;
	if (Status s = fsyncPath(trash_); !s.ok())
		return s;
	removeTree(dest);
	(void)fsyncPath(trash_);
	logger()->info("removed scan {}", std::string(id));
	return {};
}

std::vector<ScanStore::RenderUse> ScanStore::renders() const
{
	std::vector<RenderUse> out;
	for (const ScanSummary &sc : list()) {
		const fs::path folder = scans_ / sc.id / "renders";
		if (!isRealDir(folder))
			continue;
		std::error_code ec;
		for (const auto &e : fs::directory_iterator(folder, ec)) {
			const std::string rid = e.path().filename().string();
			if (!isValidRenderId(rid) || !isRealDir(e.path()))
				continue;
			RenderUse u{sc.id, rid, 0};
			for (auto it = fs::recursive_directory_iterator(e.path(), ec); !ec && it != fs::recursive_directory_iterator();
			     it.increment(ec)) {
				struct stat st;
				if (::lstat(it->path().c_str(), &st) == 0 && S_ISREG(st.st_mode))
					u.bytes += uint64_t(st.st_size);
			}
			out.push_back(std::move(u));
		}
	}
	std::sort(out.begin(), out.end(), [](const RenderUse &a, const RenderUse &b) { return a.renderId < b.renderId; });
	return out;
}

Status ScanStore::removeRender(std::string_view id, std::string_view rid)
{
	if (!exists(id) || !isValidRenderId(rid) || !isRealDir(scans_ / id / "renders" / rid))
		return notFound("no render '" + std::string(rid) + "' of scan '" + std::string(id) + "'");
	fs::path dest = trash_ / (std::string(id) + "-" + std::string(rid));
	for (int k = 1; ::access(dest.c_str(), F_OK) == 0; ++k)
		dest = trash_ / (std::string(id) + "-" + std::string(rid) + "-" + std::to_string(k));
	const fs::path src = scans_ / id / "renders" / rid;
	if (::renameat2(AT_FDCWD, src.c_str(), AT_FDCWD, dest.c_str(), RENAME_NOREPLACE) < 0)
		return ioError("cannot move to .trash:", src, errno);
	(void)fsyncPath(scans_ / id / "renders");
	removeTree(dest);
	(void)fsyncPath(trash_);
	logger()->info("removed render {} of scan {}", std::string(rid), std::string(id));
	return {};
}

int64_t ScanStore::freeMb() const
{
	struct statvfs v;
	if (stateDir_.empty() || ::statvfs(stateDir_.c_str(), &v) < 0)
		return -1;
	return int64_t((unsigned __int128)(v.f_bavail) * v.f_frsize / (1024 * 1024));
}

Status ScanStore::verify(std::string_view id) const
{
	json m;
	if (Status s = readManifest(id, m); !s.ok())
		return s;
	std::vector<std::string> bad;
	const std::string sid(id);
	if (Status s = verifyFolder(scans_ / id, m, sid, bad); !s.ok())
		return s;
	const fs::path renders = scans_ / id / "renders";
	if (isRealDir(renders)) {
		std::error_code ec;
		std::vector<std::string> rids;
		for (fs::directory_iterator it(renders, ec), end; !ec && it != end; it.increment(ec))
			rids.push_back(it->path().filename().string());
		std::sort(rids.begin(), rids.end());
		for (const auto &rid : rids) {
			json rm;
			if (Status s = readRenderManifest(id, rid, rm); !s.ok()) {
				bad.push_back(sid + "/renders/" + rid + " (" + s.message() + ")");
				continue;
			}
			verifyFolder(renders / rid, rm, sid + "/renders/" + rid, bad);
		}
	}
	if (bad.empty())
		return {};
	std::string msg = "scan " + sid + ": " + std::to_string(bad.size()) + " file(s) differ from the manifest:";
	for (size_t i = 0; i < bad.size() && i < 8; ++i)
		msg += " " + bad[i];
	return {StatusCode::IoError, msg};
}

fs::path ScanStore::currentCalibration() const
{
	const fs::path p = calibration_ / "current.yml";
	struct stat st;
	if (calibration_.empty() || ::lstat(p.c_str(), &st) < 0 || !S_ISREG(st.st_mode))
		return {};
	return p;
}

Status ScanStore::readCalibrationInfo(json &figures) const
{
	const fs::path yml = currentCalibration();
	if (yml.empty())
		return notFound("no calibration installed");
	if (Status s = readJson(calibration_ / "current.json", figures); !s.ok())
		return s;
	/* The pair is renamed into place one after the other: a crash in between leaves figures
	 * that belong to another file, which this tells. */
	if (figures.contains("file_sha256")) {
		Status hs;
		const std::string sha = sha256File(yml, hs);
		if (!hs.ok())
			return hs;
		if (figures["file_sha256"] != sha)
			return {StatusCode::BadInput, "calibration/current.json does not belong to current.yml"};
	}
	return {};
}

Status ScanStore::installCalibration(const fs::path &ymlFile, const json &figures)
{
	if (calibration_.empty())
		return {StatusCode::Internal, "the scan store is not open"};
	if (!figures.is_object() && !figures.is_null())
		return {StatusCode::InvalidArgument, "calibration figures must be a JSON object"};
	std::string yml;
	if (Status s = readSmallFile(ymlFile, yml, kMaxManifest); !s.ok())
		return s;
	Status hs;
	const std::string sha = sha256File(ymlFile, hs);
	if (!hs.ok())
		return hs;
	json info = figures.is_null() ? json::object() : figures;
	info["file"] = "calibration/current.yml";
	info["file_sha256"] = sha;
	if (!info.contains("installed"))
		info["installed"] = [] {
			const time_t t = ::time(nullptr);
			struct tm tm;
			gmtime_r(&t, &tm);
			char buf[32];
			std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
			return std::string(buf);
		}();

	const fs::path cur = calibration_ / "current.yml", curJson = calibration_ / "current.json";
	struct statx sx;
	if (::statx(AT_FDCWD, cur.c_str(), AT_SYMLINK_NOFOLLOW, STATX_BTIME | STATX_MTIME, &sx) == 0) {
		const time_t made = (sx.stx_mask & STATX_BTIME) ? time_t(sx.stx_btime.tv_sec) : time_t(sx.stx_mtime.tv_sec);
		std::string base = utcStamp(made), name = base;
		for (int k = 1; ::access((calibration_ / (name + ".yml")).c_str(), F_OK) == 0 ||
				::access((calibration_ / (name + ".json")).c_str(), F_OK) == 0;
		     ++k) {
			char suffix[16];
			std::snprintf(suffix, sizeof suffix, "-%02d", k);
			name = base + suffix;
		}
		/* Hard links: current.yml stays in place until the new one replaces it. */
		if (::link(cur.c_str(), (calibration_ / (name + ".yml")).c_str()) < 0)
			return ioError("cannot keep the previous calibration as", calibration_ / (name + ".yml"), errno);
		if (::access(curJson.c_str(), F_OK) == 0 &&
		    ::link(curJson.c_str(), (calibration_ / (name + ".json")).c_str()) < 0)
			return ioError("cannot keep the previous calibration as", calibration_ / (name + ".json"), errno);
		if (Status s = fsyncPath(calibration_); !s.ok())
			return s;
		logger()->info("kept the previous calibration as calibration/{}.yml", name);
	}
	if (Status s = writeFileAtomic(cur, yml); !s.ok())
		return s;
	if (Status s = writeFileAtomic(curJson, info.dump(2) + "\n"); !s.ok())
		return s;
	logger()->info("installed calibration/current.yml");
	return {};
}

} // namespace relicscan::station
