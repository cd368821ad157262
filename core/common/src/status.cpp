#include "relicscan/common/status.h"

namespace relicscan {

int Status::exitCode() const
{
	switch (code_) {
	case StatusCode::Ok:
		return 0;
	case StatusCode::InvalidArgument:
		return 2;
	case StatusCode::BadInput:
	case StatusCode::NotRotational:
	case StatusCode::TooFewPoints:
		return 3;
	case StatusCode::NotFound:
	case StatusCode::IoError:
		return 4;
	case StatusCode::Internal:
		break;
	}
	return 1;
}

const char *statusCodeName(StatusCode code)
{
	switch (code) {
	case StatusCode::Ok:
		return "ok";
	case StatusCode::InvalidArgument:
		return "invalid argument";
	case StatusCode::BadInput:
		return "bad input";
	case StatusCode::NotFound:
		return "not found";
	case StatusCode::NotRotational:
		return "not rotational";
	case StatusCode::TooFewPoints:
		return "too few points";
	case StatusCode::IoError:
		return "i/o error";
	case StatusCode::Internal:
		return "internal error";
	}
	return "unknown";
}

} // namespace relicscan
