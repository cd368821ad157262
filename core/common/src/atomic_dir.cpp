#include "relicscan/common/atomic_dir.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <system_error>
#include <unistd.h>

namespace relicscan {

namespace fs = std::filesystem;

namespace {

Status ioError(const std::string &what, const fs::path &path, int err)
{
	return {StatusCode::IoError, what + " " + path.string() + ": " + std::strerror(err)};
}

} // namespace

Status fsyncPath(const fs::path &path)
{
	int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
	if (fd < 0)
		return ioError("cannot open", path, errno);
	int ret = ::fsync(fd);
	int err = errno;
	::close(fd);
	/* Some file systems refuse fsync on folders (EINVAL); that is not a data loss. */
	if (ret < 0 && err != EINVAL)
		return ioError("cannot fsync", path, err);
	return {};
}

namespace {

constexpr size_t kWriteBuffer = size_t(1) << 20;

Status writeAll(int fd, const char *p, size_t left, const fs::path &path)
{
	while (left > 0) {
		ssize_t n = ::write(fd, p, left);
		if (n < 0) {
			if (errno == EINTR)
				continue;
			return ioError("cannot write", path, errno);
		}
		p += n;
		left -= static_cast<size_t>(n);
	}
	return {};
}

} // namespace

AtomicFile::~AtomicFile()
{
	discard();
}

void AtomicFile::discard()
{
	if (fd_ >= 0) {
		::close(fd_);
		::unlink(tmp_.c_str());
		fd_ = -1;
	}
}

Status AtomicFile::open(const fs::path &path)
{
	discard();
	path_ = path;
	error_ = {};
	buffer_.clear();
	/* An unpredictable name, created here and nowhere else (O_EXCL), never through a symlink
	 * planted under it (O_NOFOLLOW): a guessed "<path>.tmp-<pid>" symlink would otherwise have the
	 * write go wherever it points. */
	for (int attempt = 0; attempt < 8; ++attempt) {
		unsigned char bytes[8];
		size_t got = 0;
		while (got < sizeof bytes) {
			const ssize_t n = ::getrandom(bytes + got, sizeof bytes - got, 0);
			if (n < 0 && errno == EINTR)
				continue;
			if (n < 0)
				return error_ = ioError("getrandom for", path, errno);
			got += size_t(n);
		}
		char hex[2 * sizeof bytes + 1];
		for (size_t i = 0; i < sizeof bytes; ++i)
			std::snprintf(hex + 2 * i, 3, "%02x", bytes[i]);
		tmp_ = path;
		tmp_ += ".tmp-" + std::to_string(::getpid()) + "-" + hex;
		fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
		if (fd_ >= 0 || errno != EEXIST)
			break;
	}
	if (fd_ < 0)
		error_ = ioError("cannot create", tmp_, errno);
	return error_;
}

Status AtomicFile::flush()
{
	if (error_.ok() && !buffer_.empty())
		error_ = writeAll(fd_, buffer_.data(), buffer_.size(), tmp_);
	buffer_.clear();
	return error_;
}

Status AtomicFile::write(const void *data, size_t size)
{
	if (!error_.ok())
		return error_;
	if (fd_ < 0)
		return error_ = {StatusCode::Internal, "write to a file that is not open: " + path_.string()};
	const char *p = static_cast<const char *>(data);
	if (buffer_.size() + size <= kWriteBuffer) {
		if (buffer_.capacity() < kWriteBuffer)
			buffer_.reserve(kWriteBuffer);
		buffer_.append(p, size);
		return {};
	}
	if (Status s = flush(); !s.ok())
		return s;
	if (size >= kWriteBuffer)
		return error_ = writeAll(fd_, p, size, tmp_);
	buffer_.append(p, size);
	return {};
}

Status AtomicFile::commit(FileSync sync)
{
	if (fd_ < 0 && error_.ok())
		error_ = {StatusCode::Internal, "commit of a file that is not open: " + path_.string()};
	if (Status s = flush(); !s.ok()) {
		discard();
		return s;
	}
	if (sync == FileSync::Now && ::fsync(fd_) < 0) {
		error_ = ioError("cannot fsync", tmp_, errno);
		discard();
		return error_;
	}
	/* Staged: writeback starts now and runs alongside; the StagedDir's fsync waits for what is
	 * left. A file system without it (EINVAL, ENOSYS) loses nothing: that fsync still comes. */
	if (sync == FileSync::Staged)
		(void)::sync_file_range(fd_, 0, 0, SYNC_FILE_RANGE_WRITE);
	::close(fd_);
	fd_ = -1;
	if (::rename(tmp_.c_str(), path_.c_str()) < 0) {
		error_ = ioError("cannot rename into", path_, errno);
		::unlink(tmp_.c_str());
		return error_;
	}
	if (sync == FileSync::Staged)
		return {};
	fs::path parent = path_.parent_path();
	return fsyncPath(parent.empty() ? fs::path(".") : parent);
}

Status writeFileAtomic(const fs::path &path, std::string_view data, FileSync sync)
{
	AtomicFile f;
	if (Status s = f.open(path); !s.ok())
		return s;
	if (Status s = f.write(data.data(), data.size()); !s.ok())
		return s;
	return f.commit(sync);
}

StagedDir::~StagedDir()
{
	if (!staging_.empty() && !committed_) {
		std::error_code ec;
		fs::remove_all(staging_, ec);
	}
}

Status StagedDir::open(const fs::path &target)
{
	if (target.empty())
		return {StatusCode::InvalidArgument, "no output folder given"};
	target_ = fs::absolute(target).lexically_normal();
	if (target_.filename().empty())
		target_ = target_.parent_path();
	std::error_code ec;
	if (fs::exists(target_, ec) && !fs::is_directory(target_, ec))
		return {StatusCode::IoError, "output " + target.string() + " exists and is not a folder"};
	fs::path parent = target_.parent_path();
	fs::create_directories(parent, ec);
	if (ec)
		return {StatusCode::IoError,
			"cannot create folder " + parent.string() + ": " + ec.message()};
	std::string name = ".";
	name += target_.filename().string();
	name += ".staging-";
	name += std::to_string(::getpid());
	staging_ = parent / name;
	fs::remove_all(staging_, ec);
	if (::mkdir(staging_.c_str(), 0755) < 0) {
		int err = errno;
		staging_.clear();
		return ioError("cannot write output folder in", parent, err);
	}
	return {};
}

Status StagedDir::commit()
{
	if (staging_.empty())
		return {StatusCode::Internal, "staged folder was not opened"};
	std::error_code ec;
	for (const auto &entry : fs::directory_iterator(staging_, ec)) {
		if (entry.is_regular_file()) {
			if (Status s = fsyncPath(entry.path()); !s.ok())
				return s;
		}
	}
	if (Status s = fsyncPath(staging_); !s.ok())
		return s;

	if (!fs::exists(target_, ec)) {
		/* The whole set appears at once. */
		if (::rename(staging_.c_str(), target_.c_str()) < 0)
			return ioError("cannot rename output into", target_, errno);
	} else {
		/* The folder exists (maybe holding the user's other files): each output replaces
		 * its older version atomically; nothing else in the folder is touched. */
		for (const auto &entry : fs::directory_iterator(staging_, ec)) {
			fs::path dst = target_ / entry.path().filename();
			if (entry.is_directory(ec)) {
				fs::remove_all(dst, ec);
			}
			if (::rename(entry.path().c_str(), dst.c_str()) < 0)
				return ioError("cannot rename output into", dst, errno);
		}
		fs::remove_all(staging_, ec);
	}
	committed_ = true;
	if (Status s = fsyncPath(target_); !s.ok())
		return s;
	return fsyncPath(target_.parent_path());
}

} // namespace relicscan
