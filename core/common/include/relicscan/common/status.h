#pragma once

#include <string>
#include <utility>

namespace relicscan {

/* Why a computation could not give a result. Core reports bad input through a Status in its
 * results; the CLI turns it into one line and an exit code. */
enum class StatusCode {
	Ok = 0,
	InvalidArgument, // an option out of range
	BadInput,        // the input data is malformed (truncated, NaN, unknown format, ...)
	NotFound,        // a file or device that is not there
	NotRotational,   // the cloud is not a relic of revolution
	TooFewPoints,
	IoError,         // reading or writing failed
	Internal,
};

class Status
{
public:
	Status() = default;
	Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

	static Status okStatus() { return {}; }

	bool ok() const { return code_ == StatusCode::Ok; }
	StatusCode code() const { return code_; }
	const std::string &message() const { return message_; }

	/* Exit code the CLI uses for this status: 0 ok, 2 bad arguments, 3 bad input, 4 I/O, 1 else. */
	int exitCode() const;

private:
	StatusCode code_ = StatusCode::Ok;
	std::string message_;
};

const char *statusCodeName(StatusCode code);

} // namespace relicscan
