#include "http_api.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <fstream>
#include <map>
#include <mutex>
#include <regex>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <httplib.h>

#include "archive_sync.h"
#include "http_connection.h"
#include "relicscan/common/log.h"
#include "scan_store.h"
#include "station.h"

#ifndef RELICSCAN_VERSION
#define RELICSCAN_VERSION "0.0.0"
#endif

namespace relicscan::station {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr size_t kMaxBody = 64 * 1024;
constexpr int kMaxEventStreams = 16;
/* Threads serve connections (keep-alive included) and a request's head is read on one: more than
 * clients x max_connections_per_client of a few slow-header clients (3 x 8), so that the others are
 * served meanwhile (docs/api.md "Limits"). */
constexpr int kThreads = 64;
/* At most this many ranges in a Range header, else 416 (checkRanges, http_connection.h). */
constexpr size_t kMaxRanges = 8;

/* On every answer (the front's own refusals too). */
const std::vector<std::pair<std::string, std::string>> kSecurityHeaders = {
	{"Content-Security-Policy", "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
				    "connect-src 'self'; manifest-src 'self'; base-uri 'none'; form-action 'self'; "
				    "frame-ancestors 'none'"},
	{"X-Content-Type-Options", "nosniff"},
	{"X-Frame-Options", "DENY"},
	{"Referrer-Policy", "no-referrer"},
	{"Cross-Origin-Opener-Policy", "same-origin"},
	{"Cross-Origin-Resource-Policy", "same-origin"},
};

/* The POST routes: the only requests with a body (the front refuses a body anywhere else). */
bool takesBody(const std::string &method, const std::string &path)
{
	static const std::regex kPost(R"(/api/v1/(scans|scans/current/cancel|scans/\d{8}-\d{6}-\d{2}/unfold|calibration|calibration/continue))");
	static const std::regex kPatch(R"(/api/v1/scans/\d{8}-\d{6}-\d{2})");
	return (method == "POST" && std::regex_match(path, kPost)) ||
	       (method == "PATCH" && std::regex_match(path, kPatch)); // the find's record
}


void sendJson(httplib::Response &res, int status, const json &body)
{
	res.status = status;
	res.set_header("Cache-Control", "no-store");
	res.set_content(body.dump() + "\n", "application/json");
}

/* The state dir's absolute paths (as configured and canonical), set by bind(): errors name files
 * relative to it (its place on the station's disk is not the client's business). */
std::vector<std::string> gStateDirs;

std::string relativeToStateDir(std::string text)
{
	for (std::string d : gStateDirs) {
		while (d.size() > 1 && d.back() == '/')
			d.pop_back();
		if (d.size() <= 1)
			continue;
		std::string out;
		size_t from = 0;
		for (size_t p; (p = text.find(d, from)) != std::string::npos;) {
			out.append(text, from, p - from);
			from = p + d.size();
			if (from < text.size() && text[from] == '/')
				++from;
			else
				out += '.';
		}
		out.append(text, from, std::string::npos);
		text = std::move(out);
	}
	return text;
}

void sendError(httplib::Response &res, int status, const std::string &error, const std::string &detail)
{
	sendJson(res, status, {{"error", error}, {"detail", relativeToStateDir(detail)}});
}

void sendReply(httplib::Response &res, const StationReply &r)
{
	if (r.httpStatus >= 400) {
		sendError(res, r.httpStatus, r.error, r.detail);
		return;
	}
	json body = r.body.is_object() ? r.body : json::object();
	if (!r.id.empty() && !body.contains("id"))
		body["id"] = r.id;
	sendJson(res, r.httpStatus, body);
}

const char *reasonFor(int status)
{
	switch (status) {
	case 400:
		return "bad_request";
	case 401:
		return "unauthorized";
	case 404:
		return "not_found";
	case 405:
		return "method_not_allowed";
	case 409:
		return "conflict";
	case 413:
		return "payload_too_large";
	case 416:
		return "range_not_satisfiable";
	case 503:
		return "unavailable";
	default:
		return status >= 500 ? "internal" : "error";
	}
}

/* An integer or number query parameter; false with the message when it is not one. */
template<typename T>
bool paramNumber(const httplib::Request &req, const char *name, std::optional<T> &out, std::string &error)
{
	if (!req.has_param(name))
		return true;
	const std::string v = req.get_param_value(name);
	T value{};
	const char *b = v.data(), *e = v.data() + v.size();
	std::from_chars_result r;
	if constexpr (std::is_floating_point_v<T>) {
		try {
			size_t used = 0;
			value = static_cast<T>(std::stod(v, &used));
			r.ptr = b + used;
			r.ec = std::errc();
		} catch (...) {
			r.ptr = b;
			r.ec = std::errc::invalid_argument;
		}
		if (r.ec == std::errc() && !std::isfinite(value))
			r.ec = std::errc::invalid_argument;
	} else {
		r = std::from_chars(b, e, value);
	}
	if (v.empty() || r.ec != std::errc() || r.ptr != e) {
		error = std::string(name) + " must be a number, got \"" + v.substr(0, 32) + "\"";
		return false;
	}
	out = value;
	return true;
}

/* A JSON body's optional integer field. */
bool bodyInt(const json &body, const char *name, std::optional<int> &out, std::string &error)
{
	if (!body.contains(name))
		return true;
	const json &v = body[name];
	if (!v.is_number_integer()) {
		error = std::string(name) + " must be an integer";
		return false;
	}
	const int64_t x = v.get<int64_t>();
	if (x < INT32_MIN || x > INT32_MAX) {
		error = std::string(name) + " is out of range";
		return false;
	}
	out = static_cast<int>(x);
	return true;
}

bool bodyNumber(const json &body, const char *name, std::optional<double> &out, std::string &error)
{
	if (!body.contains(name))
		return true;
	if (!body[name].is_number()) {
		error = std::string(name) + " must be a number";
		return false;
	}
	out = body[name].get<double>();
	return true;
}

bool bodyString(const json &body, const char *name, std::string &out, std::string &error)
{
	if (!body.contains(name))
		return true;
	if (!body[name].is_string()) {
		error = std::string(name) + " must be a string";
		return false;
	}
	out = body[name].get<std::string>();
	return true;
}

/* Parses a request body as a JSON object (an empty body is {}); false with the reason. */
bool parseBody(const httplib::Request &req, json &out, std::string &error)
{
	if (req.body.empty()) {
		out = json::object();
		return true;
	}
	out = json::parse(req.body, nullptr, false);
	if (out.is_discarded()) {
		error = "the body is not valid JSON";
		return false;
	}
	if (!out.is_object()) {
		error = "the body must be a JSON object";
		return false;
	}
	return true;
}

/* The find's record fields of a body (find_record.h's checks), "" kept (a PATCH clears with it). */
bool recordFromBody(const json &body, FindRecord &out, std::string &error)
{
	FindRecord fields;
	if (Status st = recordFieldsFromJson(body, fields); !st.ok()) {
		error = st.message();
		return false;
	}
	for (const auto &[k, v] : fields)
		out[k] = v;
	return true;
}

bool onlyKnownFields(const json &body, std::initializer_list<const char *> known, std::string &error)
{
	for (auto &[key, value] : body.items()) {
		bool ok = false;
		for (const char *k : known)
			ok = ok || key == k;
		if (!ok) {
			error = "unknown field \"" + key.substr(0, 40) + "\"";
			return false;
		}
	}
	return true;
}

/* One event stream's queue of formatted events. */
struct EventQueue {
	std::mutex mutex;
	std::condition_variable cv;
	std::deque<std::string> items;
	bool closed = false;
	static constexpr size_t kMaxItems = 256; // a client that does not read loses the oldest
};

/* The routes' patterns: a scan's id, a render's id, a file's name. */
const std::string kScanId = R"((\d{8}-\d{6}-\d{2}))";
const std::string kRenderId = R"((r-\d{8}-\d{6}-\d{2}))";
const std::string kFileName = R"(([a-z0-9_]{1,48}(?:\.[a-z0-9]{1,8}){1,3}))";

} // namespace

fs::path findWebRoot(const StationConfig &config)
{
	std::vector<fs::path> candidates;
	if (!config.http.webRoot.empty())
		candidates.push_back(config.http.webRoot);
	std::error_code ec;
	const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
	if (!ec)
		candidates.push_back(exe.parent_path().parent_path() / "share/relicscan/web");
	candidates.push_back("/usr/share/relicscan/web");
#ifdef RELICSCAN_SOURCE_WEB_DIR
	candidates.push_back(RELICSCAN_SOURCE_WEB_DIR);
#endif
	for (const fs::path &c : candidates)
		if (fs::is_regular_file(c / "index.html", ec))
			return c;
	return {};
}

struct HttpApi::Impl {
	Station &station;
	StationConfig config;
	std::string token;
	fs::path webRoot;
	std::unique_ptr<httplib::Server> server;
	int port = 0;
	std::atomic<bool> stopping{false};

	std::mutex clientsMutex;
	int eventStreams = 0;

	std::mutex queuesMutex;
	std::vector<std::weak_ptr<EventQueue>> queues;

	Impl(Station &s, const StationConfig &c, std::string t) : station(s), config(c), token(std::move(t)) {}

	bool authorised(const httplib::Request &req) const
	{
		const std::string auth = req.get_header_value("Authorization");
		/* Only from the header: a token in a URL stays in histories, logs and Referer headers
		 * (the page reads events and downloads through fetch). */
		if (auth.rfind("Bearer ", 0) == 0)
			return tokensEqual(auth.substr(7), token);
		return false;
	}

	void routes();
	void setHandlers();
	void routesForPage();
	void routesForStatus();
	void routesForScans();
	void routesForRecord();
	void routesForScan();
	void routesForArchive();
	void routesForRenders();
	void routesForCalibration();
	void serveFile(httplib::Response &res, const StoredFile &f, const httplib::Request &req, const std::string &id);
	void serveEvents(const httplib::Request &req, httplib::Response &res);
	void serveStatic(const httplib::Request &req, httplib::Response &res, const std::string &name);
	bool renderRequestFromQuery(const httplib::Request &req, RenderRequest &q, std::string &error);
};

HttpApi::HttpApi(Station &station, const StationConfig &config, std::string token)
	: impl_(std::make_unique<Impl>(station, config, std::move(token)))
{
}

HttpApi::~HttpApi()
{
	stop();
}

int HttpApi::port() const
{
	return impl_->port;
}

Status HttpApi::bind()
{
	Impl &m = *impl_;
	auto log = log::category("http");
	const bool tls = !m.config.http.tlsCert.empty() && !m.config.http.tlsKey.empty();
	ConnectionLimits limits;
	limits.maxPerClient = m.config.http.maxConnectionsPerClient;
	limits.timeoutS = m.config.http.timeoutS; // keep-alive: ConnectionLimits' 5 s and 100 requests
	limits.maxBody = kMaxBody;
	limits.headTimeoutMs = std::min(m.config.http.timeoutS, 5) * 1000;
	limits.bodyTimeoutMs = m.config.http.timeoutS * 1000;
	limits.bodyAllowed = takesBody;
	limits.headers = kSecurityHeaders;
	std::string error;
	m.server = makeLimitedServer(limits, tls ? m.config.http.tlsCert.string() : std::string(),
				     tls ? m.config.http.tlsKey.string() : std::string(), error);
	if (!m.server)
		return {StatusCode::BadInput, "[http] tls_cert / tls_key: " + error};
	{
		std::error_code ec;
		gStateDirs = {m.config.storage.stateDir.lexically_normal().string(),
			      fs::weakly_canonical(m.config.storage.stateDir, ec).string()};
	}
	m.webRoot = findWebRoot(m.config);
	if (m.webRoot.empty())
		log->warn("no web page found (looked for index.html in [http] web_root, share/relicscan/web, "
			  "/usr/share/relicscan/web): the API is served, the page is not");
	httplib::Server &s = *m.server;
	s.new_task_queue = [] { return new httplib::ThreadPool(kThreads); };
	s.set_payload_max_length(kMaxBody);
	{
		httplib::Headers h;
		for (const auto &[k, v] : kSecurityHeaders)
			h.emplace(k, v);
		s.set_default_headers(h);
	}
	s.set_read_timeout(m.config.http.timeoutS, 0);
	s.set_write_timeout(m.config.http.timeoutS, 0);
	m.routes();
	if (!s.bind_to_port(m.config.http.bind, m.config.http.port))
		return {StatusCode::IoError, "[http] cannot listen on " + m.config.http.bind + ":" +
						     std::to_string(m.config.http.port) + ": " + std::strerror(errno)};
	m.port = m.config.http.port;
	log->info("listening on {}://{}:{}", tls ? "https" : "http", m.config.http.bind, m.port);
	return {};
}

void HttpApi::serve()
{
	if (impl_->server)
		impl_->server->listen_after_bind();
}

void HttpApi::stop()
{
	Impl &m = *impl_;
	if (m.stopping.exchange(true))
		return;
	{
		std::lock_guard lock(m.queuesMutex);
		for (auto &w : m.queues)
			if (auto q = w.lock()) {
				std::lock_guard ql(q->mutex);
				q->closed = true;
				q->cv.notify_all();
			}
	}
	if (m.server)
		m.server->stop();
}

void HttpApi::Impl::serveStatic(const httplib::Request &, httplib::Response &res, const std::string &name)
{
	if (webRoot.empty()) {
		sendError(res, 404, "not_found", "the web page is not installed");
		return;
	}
	const fs::path p = webRoot / name;
	struct stat st{};
	if (::lstat(p.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) {
		sendError(res, 404, "not_found", "no such page");
		return;
	}
	std::ifstream in(p, std::ios::binary);
	std::string body((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
	const std::string ext = p.extension().string();
	const char *type = ext == ".html" ? "text/html; charset=utf-8"
			   : ext == ".js" ? "text/javascript; charset=utf-8"
			   : ext == ".css" ? "text/css; charset=utf-8"
			   : ext == ".svg" ? "image/svg+xml"
			   : ext == ".png" ? "image/png"
			   : ext == ".json" ? "application/json"
					    : "application/octet-stream";
	res.set_header("Cache-Control", "no-cache");
	res.set_content(std::move(body), type);
}

void HttpApi::Impl::serveFile(httplib::Response &res, const StoredFile &f, const httplib::Request &req, const std::string &)
{
	if (!f.status.ok()) {
		sendError(res, 404, "not_found", f.status.message());
		return;
	}
	const std::string etag = "\"" + f.sha256 + "\"";
	res.set_header("ETag", etag);
	/* Stored files never change, but for the find's record (its edits). */
	res.set_header("Cache-Control", f.path.filename() == kRecordFileName ? "no-cache" : "private, max-age=31536000, immutable");
	if (req.get_header_value("If-None-Match") == etag) {
		res.status = 304;
		return;
	}
	const int fd = ::open(f.path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW | O_NOCTTY);
	struct stat st{};
	if (fd < 0 || ::fstat(fd, &st) < 0 || !S_ISREG(st.st_mode) || st.st_nlink != 1 ||
	    uint64_t(st.st_size) != f.size) {
		if (fd >= 0)
			::close(fd);
		sendError(res, 404, "not_found", "the file went away");
		return;
	}
	/* A Range (cpp-httplib's own handling is turned off in http_connection.cpp): one range served
	 * from the file, clamped; several valid ones ignored (the whole file); a bad set 416. */
	uint64_t first = 0, last = f.size ? f.size - 1 : 0;
	const int ranged = req.has_header("Range") ? checkRanges(req.get_header_value("Range"), f.size, kMaxRanges, first, last) : 0;
	if (ranged < 0) {
		::close(fd);
		res.set_header("Content-Range", "bytes */" + std::to_string(f.size));
		sendError(res, 416, "range_not_satisfiable",
			  "the ranges are not within the file's " + std::to_string(f.size) + " bytes, overlap or are more than " +
				  std::to_string(kMaxRanges));
		return;
	}
	res.set_header("Accept-Ranges", "bytes");
	uint64_t start = 0, count = f.size;
	if (ranged == 1) {
		start = first;
		count = last - first + 1;
		res.status = 206;
		res.set_header("Content-Range", "bytes " + std::to_string(first) + "-" + std::to_string(last) + "/" +
							std::to_string(f.size));
	}
	auto shared = std::make_shared<int>(fd);
	if (count == 0) {
		res.set_content("", f.contentType);
		::close(fd);
		return;
	}
	res.set_content_provider(
		count, f.contentType,
		[shared, start](size_t offset, size_t length, httplib::DataSink &sink) {
			offset += start;
			char buf[64 * 1024];
			while (length > 0) {
				const size_t want = std::min(length, sizeof buf);
				const ssize_t n = ::pread(*shared, buf, want, static_cast<off_t>(offset));
				if (n <= 0)
					return false;
				if (!sink.write(buf, static_cast<size_t>(n)))
					return false;
				offset += static_cast<size_t>(n);
				length -= static_cast<size_t>(n);
			}
			return true;
		},
		[shared](bool) { ::close(*shared); });
}

void HttpApi::Impl::serveEvents(const httplib::Request &req, httplib::Response &res)
{
	/* The streams are the token's (there is one): past the cap the oldest open one is ended for
	 * this one, so that a page reloaded, or opened on another device, gets its stream rather than
	 * a 503 while streams its holder left behind are still open. */
	bool full = false;
	{
		std::lock_guard lock(clientsMutex);
		full = eventStreams >= kMaxEventStreams;
		++eventStreams;
	}
	if (full) {
		std::lock_guard lock(queuesMutex);
		for (auto &w : queues)
			if (auto old = w.lock()) {
				std::lock_guard ql(old->mutex);
				if (!old->closed) {
					old->closed = true;
					old->cv.notify_all();
					break;
				}
			}
	}
	auto q = std::make_shared<EventQueue>();
	{
		std::lock_guard lock(queuesMutex);
		queues.erase(std::remove_if(queues.begin(), queues.end(), [](auto &w) { return w.expired(); }), queues.end());
		queues.push_back(q);
	}
	const int token = station.subscribe([q](const std::string &event, const json &data) {
		std::lock_guard lock(q->mutex);
		if (q->items.size() >= EventQueue::kMaxItems)
			q->items.pop_front();
		q->items.push_back("event: " + event + "\ndata: " + data.dump() + "\n\n");
		q->cv.notify_all();
	});
	res.set_header("Cache-Control", "no-store");
	res.set_header("X-Accel-Buffering", "no");
	const std::string addr = req.remote_addr;
	res.set_chunked_content_provider(
		"text/event-stream",
		[this, q](size_t, httplib::DataSink &sink) {
			std::string out;
			{
				/* A client that went away frees its stream (and its connection) within 250 ms,
				 * not at the next keep-alive comment 15 s later. */
				std::unique_lock lock(q->mutex);
				const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(15);
				while (!q->cv.wait_for(lock, std::chrono::milliseconds(250),
						       [&] { return !q->items.empty() || q->closed; }) &&
				       std::chrono::steady_clock::now() < until) {
					lock.unlock();
					const bool gone = stopping || (sink.is_writable && !sink.is_writable());
					lock.lock();
					if (gone)
						return false;
				}
				if (q->closed || stopping)
					return false;
				if (q->items.empty())
					out = ": keep-alive\n\n";
				while (!q->items.empty()) {
					out += q->items.front();
					q->items.pop_front();
				}
			}
			return sink.write(out.data(), out.size());
		},
		[this, token, addr](bool) {
			station.unsubscribe(token);
			std::lock_guard lock(clientsMutex);
			--eventStreams;
		});
}

bool HttpApi::Impl::renderRequestFromQuery(const httplib::Request &req, RenderRequest &q, std::string &error)
{
	std::optional<int> width;
	if (!paramNumber(req, "rows", q.rows, error) || !paramNumber(req, "cols", q.cols, error) ||
	    !paramNumber(req, "rotate_deg", q.rotateDeg, error) || !paramNumber(req, "width", width, error))
		return false;
	if (width)
		q.widthPx = *width;
	if (req.has_param("filter")) {
		const std::string f = req.get_param_value("filter");
		const size_t colon = f.find(':');
		try {
			size_t a = 0, b = 0;
			if (colon == std::string::npos)
				throw std::invalid_argument("no colon");
			const double lo = std::stod(f.substr(0, colon), &a);
			const double hi = std::stod(f.substr(colon + 1), &b);
			if (a != colon || b != f.size() - colon - 1)
				throw std::invalid_argument("trailing");
			q.filterLo = lo;
			q.filterHi = hi;
		} catch (...) {
			error = "filter must be LO:HI, two numbers in 0..1";
			return false;
		}
	}
	for (auto [name, field] : {std::pair{"method", &q.method}, std::pair{"guide", &q.guide},
				   std::pair{"split", &q.split}, std::pair{"image", &q.image},
				   std::pair{"face", &q.face}})
		if (req.has_param(name))
			*field = req.get_param_value(name);
	return true;
}

void HttpApi::Impl::routes()
{
	/* In this order: a request takes the first route whose pattern matches it. */
	setHandlers();
	routesForPage();
	routesForStatus();
	routesForScans();
	routesForRecord();
	routesForScan();
	routesForArchive();
	routesForRenders();
	routesForCalibration();
}

/* What every request goes through: the token first, then the API's caching and the log line; the
 * answers to errors and exceptions. */
void HttpApi::Impl::setHandlers()
{
	httplib::Server &s = *server;
	auto log = log::category("http");

	/* The token before any route (the per-client limit is on connections: http_connection.h). */
	s.set_pre_routing_handler([this](const httplib::Request &req, httplib::Response &res) {
		if (stopping) {
			sendError(res, 503, "stopping", "the station is shutting down");
			return httplib::Server::HandlerResponse::Handled;
		}
		const bool api = req.path.rfind("/api/", 0) == 0;
		if (api && req.path != "/api/v1/health" && !authorised(req)) {
			res.set_header("WWW-Authenticate", "Bearer realm=\"relicscan\"");
			sendError(res, 401, "unauthorized",
				  "a valid token is needed (Authorization: Bearer <token>; relicscan token prints it)");
			return httplib::Server::HandlerResponse::Handled;
		}
		return httplib::Server::HandlerResponse::Unhandled;
	});
	s.set_post_routing_handler([this](const httplib::Request &req, httplib::Response &res) {
		if (req.path.rfind("/api/", 0) == 0 && !res.has_header("Cache-Control"))
			res.set_header("Cache-Control", "no-store");
		log::category("http")->debug("{} {} {}", req.method, req.path, res.status);
	});
	s.set_error_handler(httplib::Server::HandlerWithResponse([](const httplib::Request &, httplib::Response &res) {
		if (res.body.empty() && !res.is_chunked_content_provider_ && !res.content_provider_ && res.status != 304)
			sendError(res, res.status, reasonFor(res.status),
				  res.status == 413 ? "the body is larger than 64 KiB"
				  : res.status == 404 ? "no such path"
				  : res.status == 400 ? "the request could not be read (a POST needs a Content-Length, 0 for no body)"
						      : "the request failed");
		return httplib::Server::HandlerResponse::Handled;
	}));
	s.set_exception_handler([log](const httplib::Request &req, httplib::Response &res, std::exception_ptr ep) {
		std::string what = "unknown";
		try {
			std::rethrow_exception(ep);
		} catch (const std::exception &e) {
			what = e.what();
		} catch (...) {
		}
		log->error("{} {}: {}", req.method, req.path, what);
		sendError(res, 500, "internal", what);
	});
}

/* The page: index.html and its files. */
void HttpApi::Impl::routesForPage()
{
	httplib::Server &s = *server;
	s.Get("/", [this](const httplib::Request &req, httplib::Response &res) { serveStatic(req, res, "index.html"); });
	s.Get(R"(/([a-z0-9_-]{1,64}\.(html|js|css|svg|png|json)))",
	      [this](const httplib::Request &req, httplib::Response &res) { serveStatic(req, res, req.matches[1]); });
}

/* The station's health (no token), status and events. */
void HttpApi::Impl::routesForStatus()
{
	httplib::Server &s = *server;
	s.Get("/api/v1/health", [](const httplib::Request &, httplib::Response &res) {
		sendJson(res, 200, {{"ok", true}, {"version", RELICSCAN_VERSION}});
	});
	s.Get("/api/v1/status",
	      [this](const httplib::Request &, httplib::Response &res) { sendJson(res, 200, station.status()); });
	s.Get("/api/v1/events", [this](const httplib::Request &req, httplib::Response &res) { serveEvents(req, res); });
}

/* Scans: start one, cancel the current one, the list. */
void HttpApi::Impl::routesForScans()
{
	httplib::Server &s = *server;
	s.Post("/api/v1/scans", [this](const httplib::Request &req, httplib::Response &res) {
		json body;
		std::string error;
		ScanRequest r;
		if (!parseBody(req, body, error) ||
		    !onlyKnownFields(body, {"views", "rows", "cols", "site", "trench", "context", "find", "material",
					    "operator", "notes"}, error) ||
		    !bodyInt(body, "views", r.views, error) || !bodyInt(body, "rows", r.rows, error) ||
		    !bodyInt(body, "cols", r.cols, error) || !recordFromBody(body, r.record, error)) {
			sendError(res, 400, "invalid_request", error);
			return;
		}
		sendReply(res, station.startScan(r));
	});
	s.Post("/api/v1/scans/current/cancel",
	       [this](const httplib::Request &, httplib::Response &res) { sendReply(res, station.cancel()); });
	s.Get("/api/v1/scans", [this](const httplib::Request &req, httplib::Response &res) {
		/* ?find=...&context=...: the scans whose record has that find number / context. */
		std::string error;
		json query = json::object();
		for (const char *f : {"find", "context"})
			if (req.has_param(f))
				query[f] = req.get_param_value(f);
		FindRecord filter;
		for (const auto &[key, value] : req.params)
			if (key != "find" && key != "context")
				error = "unknown query parameter \"" + key.substr(0, 40) + "\" (find, context)";
		if (error.empty() && !recordFromBody(query, filter, error))
			error = "query: " + error;
		if (!error.empty()) {
			sendError(res, 400, "invalid_request", error);
			return;
		}
		json list = json::array();
		for (const ScanSummary &sc : station.store().list()) {
			RecordFile rf;
			(void)readRecord(station.store().scanDir(sc.id), rf);
			bool keep = true;
			for (const auto &[f, v] : filter)
				keep = keep && rf.record.count(f) && rf.record.at(f) == v;
			if (!keep)
				continue;
			list.push_back({{"id", sc.id},
					{"status", sc.status},
					{"started", sc.started},
					{"points", sc.points},
					{"record", recordJson(rf.record)},
					{"edits", rf.log.size()},
					{"thumbnail", sc.hasUnfolded ? json("/api/v1/scans/" + sc.id + "/files/unfolded.png")
								     : json(nullptr)}});
			/* A sherd's rim diameter +- sd, EVE and arc (its manifest's unfold.sherd). */
			if (sc.sherd.is_object())
				list.back()["sherd"] = sc.sherd;
		}
		/* Each scan's place in the archive's queue ([archive] enabled): queued, sending, archived, failed. */
		if (ArchiveSync *archive = station.archive())
			for (json &sc : list)
				sc["archive"] = archive->stateOf(sc["id"].get<std::string>());
		sendJson(res, 200, {{"scans", list}});
	});
}

/* The find's record (find_record.h): read, edit (each change logged), the last used, a label. */
void HttpApi::Impl::routesForRecord()
{
	httplib::Server &s = *server;
	s.Get("/api/v1/scans/" + kScanId + "/record", [this](const httplib::Request &req, httplib::Response &res) {
		const std::string sid = req.matches[1];
		RecordFile rf;
		if (!station.store().exists(sid)) {
			sendError(res, 404, "not_found", "no scan " + sid);
			return;
		}
		if (Status st = readRecord(station.store().scanDir(sid), rf); !st.ok()) {
			sendError(res, 500, "storage", "scan " + sid + ": " + st.message());
			return;
		}
		json body = recordFileJson(rf);
		body["id"] = sid;
		sendJson(res, 200, body);
	});
	s.Patch("/api/v1/scans/" + kScanId, [this](const httplib::Request &req, httplib::Response &res) {
		json body;
		std::string error, by;
		FindRecord changes;
		if (!parseBody(req, body, error) ||
		    !onlyKnownFields(body, {"site", "trench", "context", "find", "material", "operator", "notes", "by"},
				     error) ||
		    !bodyString(body, "by", by, error) || !recordFromBody(body, changes, error)) {
			sendError(res, 400, "invalid_request", error);
			return;
		}
		FindRecord byChecked; // "by" as the operator field is checked (length, control characters)
		if (Status st = recordFieldsFromJson(json{{"operator", by}}, byChecked); !st.ok()) {
			sendError(res, 400, "invalid_request", "by" + st.message().substr(std::string("operator").size()));
			return;
		}
		if (changes.empty()) {
			sendError(res, 400, "invalid_request", "nothing to change: give one of site, trench, context, find, "
							       "material, operator, notes");
			return;
		}
		if (by.empty())
			by = changes.count("operator") ? changes["operator"] : station.lastUsedRecord()["operator"];
		if (by.empty())
			by = "unknown";
		sendReply(res, station.editRecord(req.matches[1], changes, by));
	});
	s.Get("/api/v1/record/last", [this](const httplib::Request &, httplib::Response &res) {
		sendJson(res, 200, {{"record", recordJson(station.lastUsedRecord())}});
	});
	s.Post("/api/v1/label/read", [this](const httplib::Request &, httplib::Response &res) {
		sendReply(res, station.readLabel());
	});
}

/* One scan: its manifest, its deletion, its files, its renders' files and manifests. */
void HttpApi::Impl::routesForScan()
{
	httplib::Server &s = *server;
	s.Get("/api/v1/scans/" + kScanId, [this](const httplib::Request &req, httplib::Response &res) {
		json m;
		const std::string sid = req.matches[1];
		if (Status st = station.store().readManifest(sid, m); !st.ok()) {
			sendError(res, 404, "not_found", "no scan " + sid);
			return;
		}
		sendJson(res, 200, m);
	});
	s.Delete("/api/v1/scans/" + kScanId, [this](const httplib::Request &req, httplib::Response &res) {
		sendReply(res, station.deleteScan(req.matches[1]));
	});
	s.Get("/api/v1/scans/" + kScanId + "/files/" + kFileName, [this](const httplib::Request &req, httplib::Response &res) {
		serveFile(res, station.store().file(std::string(req.matches[1]), std::string(req.matches[2])), req,
			  req.matches[1]);
	});
	s.Get("/api/v1/scans/" + kScanId + "/renders/" + kRenderId + "/files/" + kFileName,
	      [this](const httplib::Request &req, httplib::Response &res) {
		      serveFile(res,
				station.store().renderFile(std::string(req.matches[1]), std::string(req.matches[2]),
							   std::string(req.matches[3])),
				req, req.matches[1]);
	      });
	s.Get("/api/v1/scans/" + kScanId + "/renders/" + kRenderId, [this](const httplib::Request &req, httplib::Response &res) {
		json m;
		if (!station.store().readRenderManifest(std::string(req.matches[1]), std::string(req.matches[2]), m).ok()) {
			sendError(res, 404, "not_found", "no such render");
			return;
		}
		sendJson(res, 200, m);
	});
}

/* One scan as one tar file: its folder, or a BagIt package. */
void HttpApi::Impl::routesForArchive()
{
	httplib::Server &s = *server;
	s.Get("/api/v1/scans/" + kScanId + "/archive", [this](const httplib::Request &req, httplib::Response &res) {
		const std::string sid = req.matches[1];
		if (!station.store().exists(sid)) {
			sendError(res, 404, "not_found", "no scan " + sid);
			return;
		}
		/* format=tar (the scan's folder as it is) or format=bagit (a BagIt 1.0 package, RFC
		 * 8493: planned, its files hashed, before the first byte is sent). */
		const std::string format = req.has_param("format") ? req.get_param_value("format") : "tar";
		std::shared_ptr<BagPlan> bag;
		if (format == "bagit") {
			bag = std::make_shared<BagPlan>(planBag(station.store().scanDir(sid),
								scanBagInfo(station.store().scanDir(sid), station.config().archive.sourceOrganization),
								baggingDateToday()));
			if (!bag->status.ok()) {
				sendError(res, 500, "storage", "scan " + sid + " cannot be bagged: " + bag->status.message());
				return;
			}
		} else if (format != "tar") {
			sendError(res, 400, "invalid_field", "format must be tar or bagit");
			return;
		}
		res.set_header("Content-Disposition", "attachment; filename=\"relicscan-" + sid + (bag ? "-bagit" : "") + ".tar\"");
		res.set_chunked_content_provider("application/x-tar", [this, sid, bag](size_t, httplib::DataSink &sink) {
			Status st = station.store().writeArchive(
				sid, [&](const char *data, size_t size) { return sink.write(data, size); }, bag.get());
			if (!st.ok()) {
				log::category("http")->warn("archive of {}: {}", sid, st.message());
				return false;
			}
			sink.done();
			return true;
		});
	});
}

/* One scan's development: a preview, a render saved. */
void HttpApi::Impl::routesForRenders()
{
	httplib::Server &s = *server;
	s.Get("/api/v1/scans/" + kScanId + "/preview", [this](const httplib::Request &req, httplib::Response &res) {
		RenderRequest q;
		std::string error;
		if (!renderRequestFromQuery(req, q, error)) {
			sendError(res, 400, "invalid_field", error);
			return;
		}
		PreviewReply p = station.preview(req.matches[1], q);
		if (p.reply.httpStatus >= 400) {
			sendReply(res, p.reply);
			return;
		}
		char buf[64];
		std::snprintf(buf, sizeof buf, "%.6g", p.mmPerPx);
		res.set_header("X-Mm-Per-Px", buf);
		std::snprintf(buf, sizeof buf, "%.6g", p.widthMm);
		res.set_header("X-Image-Width-Mm", buf);
		std::snprintf(buf, sizeof buf, "%.6g", p.heightMm);
		res.set_header("X-Image-Height-Mm", buf);
		res.set_header("Access-Control-Expose-Headers", "X-Mm-Per-Px, X-Image-Width-Mm, X-Image-Height-Mm");
		res.set_header("Cache-Control", "no-store");
		res.set_content(std::string(p.png.begin(), p.png.end()), "image/png");
	});
	s.Post("/api/v1/scans/" + kScanId + "/unfold", [this](const httplib::Request &req, httplib::Response &res) {
		json body;
		std::string error;
		RenderRequest q;
		if (!parseBody(req, body, error) ||
		    !onlyKnownFields(body, {"rows", "cols", "rotate_deg", "filter", "method", "guide", "split", "face"}, error) ||
		    !bodyInt(body, "rows", q.rows, error) || !bodyInt(body, "cols", q.cols, error) ||
		    !bodyNumber(body, "rotate_deg", q.rotateDeg, error) || !bodyString(body, "method", q.method, error) ||
		    !bodyString(body, "guide", q.guide, error) || !bodyString(body, "split", q.split, error) ||
		    !bodyString(body, "face", q.face, error)) {
			sendError(res, 400, "invalid_request", error);
			return;
		}
		if (body.contains("filter")) {
			const json &f = body["filter"];
			if (!f.is_array() || f.size() != 2 || !f[0].is_number() || !f[1].is_number()) {
				sendError(res, 400, "invalid_request", "filter must be [lo, hi], two numbers in 0..1");
				return;
			}
			q.filterLo = f[0].get<double>();
			q.filterHi = f[1].get<double>();
		}
		sendReply(res, station.saveRender(req.matches[1], q));
	});
}

/* The rig's calibration: start, continue after a placement. */
void HttpApi::Impl::routesForCalibration()
{
	httplib::Server &s = *server;
	s.Post("/api/v1/calibration",
	       [this](const httplib::Request &, httplib::Response &res) { sendReply(res, station.startCalibration()); });
	s.Post("/api/v1/calibration/continue", [this](const httplib::Request &, httplib::Response &res) {
		sendReply(res, station.continueCalibration());
	});
}

} // namespace relicscan::station
