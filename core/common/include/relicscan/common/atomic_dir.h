#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "relicscan/common/status.h"

namespace relicscan {

/* When a committed file's data reaches the disk: before commit() returns (Now: fsync of the
 * file and its folder), or later, for a file in a StagedDir, whose commit() fsyncs every file
 * before the folder becomes visible (Staged: the disk is only asked to start writing, so that
 * the writing overlaps what the program does next instead of holding the writer up). */
enum class FileSync { Now, Staged };

/* A file written in pieces that is complete or absent: the pieces go through a buffer to
 * "<path>.tmp-<pid>-<16 random hex digits>", created with O_EXCL | O_NOFOLLOW; commit() flushes,
 * fsyncs (see FileSync), renames it over path and fsyncs the folder. Without commit() (an error
 * on the way, an exception) the temporary file is removed. */
class AtomicFile
{
public:
	AtomicFile() = default;
	~AtomicFile();
	AtomicFile(const AtomicFile &) = delete;
	AtomicFile &operator=(const AtomicFile &) = delete;

	Status open(const std::filesystem::path &path);
	/* Appends; the first error is kept and returned by every later call and by commit(). */
	Status write(const void *data, size_t size);
	Status commit(FileSync sync = FileSync::Now);

private:
	Status flush();
	void discard();

	std::filesystem::path path_, tmp_;
	int fd_ = -1;
	Status error_;
	std::string buffer_;
};

/* Writes a file so that it is complete or absent: data goes to an AtomicFile's temporary, is
 * fsync'ed, then renamed over path, and the folder is fsync'ed (with FileSync::Staged: see there). */
Status writeFileAtomic(const std::filesystem::path &path, std::string_view data, FileSync sync = FileSync::Now);

/* Fsyncs a file or folder by path. */
Status fsyncPath(const std::filesystem::path &path);

/* A folder of outputs that becomes visible all at once: files are written into a hidden staging
 * folder next to the target, and commit() fsyncs them and renames the staging folder into place
 * (replacing an earlier output folder of the same name). If commit() is not called, the staging
 * folder is removed on destruction, so a failure leaves nothing half-written. */
class StagedDir
{
public:
	StagedDir() = default;
	~StagedDir();
	StagedDir(const StagedDir &) = delete;
	StagedDir &operator=(const StagedDir &) = delete;

	/* Creates the staging folder for target; fails if target's parent cannot be written. */
	Status open(const std::filesystem::path &target);

	const std::filesystem::path &path() const { return staging_; }
	std::filesystem::path file(std::string_view name) const { return staging_ / name; }

	Status commit();

private:
	std::filesystem::path target_;
	std::filesystem::path staging_;
	bool committed_ = false;
};

} // namespace relicscan
