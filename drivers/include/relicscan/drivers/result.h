#pragma once

#include <optional>
#include <string>
#include <utility>

namespace relicscan::drivers {

/*
 * Errors are values across every driver interface: an int that is 0 or a negative errno
 * (-ENODEV, -ETIMEDOUT, -EINVAL, ...), and where a value comes back, a Result<T> that holds
 * either the value or such an errno with a one-line reason. No exception crosses an interface.
 */
template<typename T>
class Result
{
public:
	Result(T value) : value_(std::move(value)) {}

	static Result failure(int error, std::string message)
	{
		Result r;
		r.error_ = error < 0 ? error : -error;
		if (r.error_ == 0)
			r.error_ = -1;
		r.message_ = std::move(message);
		return r;
	}

	/* Carries another result's failure over to this type. */
	template<typename U>
	static Result failureFrom(const Result<U> &other)
	{
		return failure(other.error(), other.message());
	}

	bool ok() const { return value_.has_value(); }
	explicit operator bool() const { return ok(); }
	int error() const { return error_; }
	const std::string &message() const { return message_; }

	T &value() & { return *value_; }
	const T &value() const & { return *value_; }
	T &&value() && { return std::move(*value_); }
	T *operator->() { return &*value_; }
	const T *operator->() const { return &*value_; }
	T &operator*() { return *value_; }
	const T &operator*() const { return *value_; }

private:
	Result() = default;

	std::optional<T> value_;
	int error_ = 0;
	std::string message_;
};

/* "ENODEV (No such device)" for -ENODEV; "ok" for 0. */
std::string errorName(int error);

} // namespace relicscan::drivers
