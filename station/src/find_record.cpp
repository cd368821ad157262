#include "find_record.h"
#include "relicscan/common/xml_escape.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>
#include <opencv2/wechat_qrcode.hpp>

#include "relicscan/common/atomic_dir.h"
#include "relicscan/common/log.h"
#include "relicscan/sl/image.h"
#include "scan_store.h"

namespace relicscan::station
{

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace
{

constexpr const char *kNextName = "find.json.next";
constexpr const char *kLastUsedName = "last_record.json";
constexpr std::array<const char *, 3> kRemembered = {"site", "trench", "operator"};
constexpr std::array<const char *, 5> kLabelFields
    = {"site", "trench", "context", "find", "material"};

std::mutex gEditMutex; // one edit at a time (find.json.next is one name per scan)

auto logger()
{
	return log::category("record");
}

size_t codePoints(std::string_view s)
{
	return static_cast<size_t>(std::count_if(s.begin(), s.end(),
	    [](char c) { return (static_cast<unsigned char>(c) & 0xC0) != 0x80; }));
}

Status readJsonFile(const fs::path &p, json &out)
{
	std::ifstream in(p, std::ios::binary);
	if (!in)
		return {StatusCode::NotFound, p.filename().string() + " is missing"};
	out = json::parse(in, nullptr, false);
	if (out.is_discarded() || !out.is_object())
		return {StatusCode::IoError, p.filename().string() + " is not a JSON object"};
	return {};
}

std::string readAll(const fs::path &p)
{
	std::ifstream in(p, std::ios::binary);
	std::ostringstream s;
	s << in.rdbuf();
	return s.str();
}

FindRecord recordOf(const json &j)
{
	FindRecord r;
	if (!j.is_object())
		return r;
	for (const char *f : kRecordFields)
		if (j.contains(f) && j[f].is_string() && !j[f].get<std::string>().empty())
			r[f] = j[f].get<std::string>();
	return r;
}

std::string valueOf(const FindRecord &r, const std::string &f)
{
	const auto it = r.find(f);
	return it == r.end() ? std::string() : it->second;
}

int hexDigit(char c)
{
	if (c >= '0' && c <= '9')
		return c - '0';
	if (c >= 'a' && c <= 'f')
		return c - 'a' + 10;
	if (c >= 'A' && c <= 'F')
		return c - 'A' + 10;
	return -1;
}


/* At most n code points of s, "..." when cut (the code carries the whole value). */
std::string printable(std::string_view s, size_t n)
{
	if (codePoints(s) <= n)
		return std::string(s);
	std::string out;
	size_t count = 0;
	for (char c : s) {
		if ((static_cast<unsigned char>(c) & 0xC0) != 0x80 && ++count > n - 1)
			break;
		out += c;
	}
	return out + "\xE2\x80\xA6";
}

} // namespace

size_t recordFieldLimit(std::string_view field)
{
	return field == "notes" ? 2000 : 120;
}

bool isRecordField(std::string_view field)
{
	return std::find(kRecordFields.begin(), kRecordFields.end(), field) != kRecordFields.end();
}

Status recordFieldsFromJson(const json &object, FindRecord &out)
{
	for (const char *f : kRecordFields) {
		if (!object.contains(f))
			continue;
		const json &v = object[f];
		if (!v.is_string())
			return {StatusCode::BadInput, std::string(f) + " must be a string"};
		const std::string s = v.get<std::string>();
		if (codePoints(s) > recordFieldLimit(f))
			return {StatusCode::BadInput,
			    std::string(f) + " is longer than "
				+ std::to_string(recordFieldLimit(f)) + " characters"};
		const bool notes = std::string_view(f) == "notes";
		for (char c : s) {
			const auto u = static_cast<unsigned char>(c);
			if ((u < 0x20 || u == 0x7F) && !(notes && (c == '\n' || c == '\t')))
				return {StatusCode::BadInput,
				    std::string(f) + " holds a control character"
					+ (notes ? " (a newline or tab only)" : "")};
		}
		out[f] = s;
	}
	return {};
}

json recordJson(const FindRecord &record)
{
	json j = json::object();
	for (const char *f : kRecordFields)
		j[f] = valueOf(record, f);
	return j;
}

json recordFileJson(const RecordFile &file)
{
	return {{"record", recordJson(file.record)}, {"original", recordJson(file.original)},
	    {"created", file.created}, {"log", file.log}};
}

Status writeNewRecord(
    const fs::path &folder, const FindRecord &record, const std::string &createdIso)
{
	RecordFile f;
	f.record = f.original = record;
	f.created = createdIso;
	return writeFileAtomic(folder / kRecordFileName, recordFileJson(f).dump(2) + "\n");
}

Status readRecord(const fs::path &scanDir, RecordFile &out)
{
	out = {};
	json j;
	Status s = readJsonFile(scanDir / kRecordFileName, j);
	if (s.code() == StatusCode::NotFound)
		return {};
	if (!s.ok())
		return s;
	out.present = true;
	out.record = recordOf(j.value("record", json::object()));
	out.original = recordOf(j.value("original", json::object()));
	out.created = j.contains("created") && j["created"].is_string()
	    ? j["created"].get<std::string>()
	    : "";
	if (j.contains("log") && j["log"].is_array())
		out.log = j["log"];
	return {};
}

Status editRecord(const fs::path &scanDir, const FindRecord &changes, const std::string &by,
    const std::string &atIso, RecordFile &out)
{
	std::lock_guard lock(gEditMutex);
	if (Status s = readRecord(scanDir, out); !s.ok())
		return s;
	if (!out.present) {
		/* A scan stored before the record: its original is the empty record. */
		out.created = atIso;
	}
	bool changed = false;
	for (const auto &[field, value] : changes) {
		if (!isRecordField(field))
			return {StatusCode::BadInput, "unknown field \"" + field + "\""};
		const std::string old = valueOf(out.record, field);
		if (old == value)
			continue;
		out.log.push_back(
		    {{"at", atIso}, {"by", by}, {"field", field}, {"old", old}, {"new", value}});
		if (value.empty())
			out.record.erase(field);
		else
			out.record[field] = value;
		changed = true;
	}
	if (!changed)
		return {};
	json manifest;
	if (Status s = readJsonFile(scanDir / "manifest.json", manifest); !s.ok())
		return s;
	if (!manifest.contains("files") || !manifest["files"].is_object())
		return {StatusCode::IoError, "the scan's manifest has no files"};
	/* 1. The new record beside the old one. */
	const std::string text = recordFileJson(out).dump(2) + "\n";
	const fs::path next = scanDir / kNextName;
	if (Status s = writeFileAtomic(next, text); !s.ok())
		return s;
	/* 2. The manifest names its checksum (the commit point). */
	Status hs;
	const std::string sha = sha256Text(text, hs);
	if (!hs.ok())
		return hs;
	manifest["files"][kRecordFileName] = {{"size", text.size()}, {"sha256", sha}};
	if (Status s = writeFileAtomic(scanDir / "manifest.json", manifest.dump(2) + "\n");
	    !s.ok()) {
		::unlink(next.c_str());
		return s;
	}
	/* 3. In place. */
	if (::rename(next.c_str(), (scanDir / kRecordFileName).c_str()) != 0)
		return {StatusCode::IoError,
		    "cannot rename find.json.next: " + std::string(std::strerror(errno))};
	if (Status s = fsyncPath(scanDir); !s.ok())
		return s;
	out.present = true;
	return {};
}

int recoverRecordEdits(const fs::path &scansDir)
{
	int touched = 0;
	std::error_code ec;
	for (fs::directory_iterator it(scansDir, ec), end; !ec && it != end; it.increment(ec)) {
		const fs::path dir = it->path();
		if (!isValidScanId(dir.filename().string()) || !it->is_directory())
			continue;
		bool any = false;
		std::vector<fs::path> temps;
		for (fs::directory_iterator f(dir, ec), e; !ec && f != e; f.increment(ec)) {
			const std::string n = f->path().filename().string();
			if (n.rfind("find.json.tmp-", 0) == 0
			    || n.rfind("find.json.next.tmp-", 0) == 0
			    || n.rfind("manifest.json.tmp-", 0) == 0)
				temps.push_back(f->path());
		}
		ec.clear();
		for (const fs::path &t : temps) {
			logger()->warn("{}: removing {} (an edit of the record interrupted)",
			    dir.filename().string(), t.filename().string());
			::unlink(t.c_str());
			any = true;
		}
		const fs::path next = dir / kNextName;
		struct stat st {
		};
		if (::lstat(next.c_str(), &st) == 0) {
			json manifest;
			Status hs;
			const std::string sha = sha256Text(readAll(next), hs);
			const bool committed = readJsonFile(dir / "manifest.json", manifest).ok()
			    && hs.ok() && manifest.contains("files")
			    && manifest["files"].contains(kRecordFileName)
			    && manifest["files"][kRecordFileName].value("sha256", "") == sha;
			if (committed) {
				::rename(next.c_str(), (dir / kRecordFileName).c_str());
				logger()->warn(
				    "{}: the record's edit finished (its manifest had it)",
				    dir.filename().string());
			} else {
				::unlink(next.c_str());
				logger()->warn(
				    "{}: the record's edit undone (its manifest had not got it)",
				    dir.filename().string());
			}
			any = true;
		}
		if (any) {
			(void)fsyncPath(dir);
			++touched;
		}
	}
	return touched;
}

FindRecord loadLastUsed(const fs::path &stateDir)
{
	json j;
	if (!readJsonFile(stateDir / kLastUsedName, j).ok())
		return {};
	FindRecord r = recordOf(j), out;
	for (const char *f : kRemembered)
		if (r.count(f))
			out[f] = r[f];
	return out;
}

Status saveLastUsed(const fs::path &stateDir, const FindRecord &record)
{
	FindRecord last = loadLastUsed(stateDir);
	bool changed = false;
	for (const char *f : kRemembered) {
		const std::string v = valueOf(record, f);
		if (!v.empty() && last[f] != v) {
			last[f] = v;
			changed = true;
		}
	}
	if (!changed)
		return {};
	json j = json::object();
	for (const char *f : kRemembered)
		j[f] = valueOf(last, f);
	return writeFileAtomic(stateDir / kLastUsedName, j.dump(2) + "\n");
}

bool isLabelField(std::string_view field)
{
	return std::find(kLabelFields.begin(), kLabelFields.end(), field) != kLabelFields.end();
}

std::string formatLabel(const FindRecord &fields)
{
	std::string out = kLabelPrefix;
	for (const char *f : kLabelFields) {
		const std::string v = valueOf(fields, f);
		if (v.empty() && std::string_view(f) == "material")
			continue;
		out += ';';
		out += f;
		out += '=';
		for (char c : v) {
			const auto u = static_cast<unsigned char>(c);
			if (c == '%' || c == ';' || c == '=' || u < 0x20 || u == 0x7F) {
				char buf[4];
				std::snprintf(buf, sizeof buf, "%%%02X", u);
				out += buf;
			} else
				out += c;
		}
	}
	return out;
}

Status parseLabel(std::string_view text, FindRecord &out)
{
	out.clear();
	const std::string prefix = std::string(kLabelPrefix) + ";";
	if (text.substr(0, prefix.size()) != prefix && text != kLabelPrefix)
		return {StatusCode::BadInput,
		    "not a find label (it does not start with " + std::string(kLabelPrefix) + ";)"};
	size_t pos = std::min(text.size(), prefix.size());
	while (pos < text.size()) {
		size_t end = text.find(';', pos);
		if (end == std::string_view::npos)
			end = text.size();
		const std::string_view item = text.substr(pos, end - pos);
		pos = end + 1;
		if (item.empty())
			continue;
		const size_t eq = item.find('=');
		if (eq == std::string_view::npos)
			return {StatusCode::BadInput,
			    "label: \"" + std::string(item.substr(0, 40)) + "\" is not key=value"};
		const std::string key(item.substr(0, eq));
		if (!isLabelField(key))
			return {StatusCode::BadInput,
			    "label: unknown field \"" + key.substr(0, 40) + "\""};
		if (out.count(key))
			return {StatusCode::BadInput, "label: " + key + " given twice"};
		std::string value;
		const std::string_view raw = item.substr(eq + 1);
		for (size_t k = 0; k < raw.size(); ++k) {
			if (raw[k] == '%') {
				const int hi = k + 2 < raw.size() ? hexDigit(raw[k + 1]) : -1;
				const int lo = k + 2 < raw.size() ? hexDigit(raw[k + 2]) : -1;
				if (hi < 0 || lo < 0)
					return {StatusCode::BadInput,
					    "label: " + key + " has a bad %XX escape"};
				value += static_cast<char>(hi * 16 + lo);
				k += 2;
			} else
				value += raw[k];
		}
		out[key] = value;
	}
	json j = json::object();
	for (const auto &[k, v] : out)
		j[k] = v;
	FindRecord checked;
	if (Status s = recordFieldsFromJson(j, checked); !s.ok())
		return {StatusCode::BadInput, "label: " + s.message()};
	if (valueOf(out, "find").empty())
		return {StatusCode::BadInput, "label: no find number"};
	for (auto it = out.begin(); it != out.end();)
		it = it->second.empty() ? out.erase(it) : std::next(it);
	return {};
}

LabelRead readLabelFromImage(const sl::Image &frame)
{
	LabelRead r;
	if (frame.empty() || (frame.channels != 1 && frame.channels != 3)) {
		r.status
		    = {StatusCode::InvalidArgument, "no grey or RGB frame to read a label from"};
		return r;
	}
	cv::Mat m(frame.height, frame.width, frame.channels == 1 ? CV_8UC1 : CV_8UC3,
	    const_cast<uint8_t *>(frame.data.data()));
	cv::Mat grey;
	if (frame.channels == 3)
		cv::cvtColor(m, grey, cv::COLOR_RGB2GRAY);
	else
		grey = m;
	/* OpenCV's QR detector (objdetect) says whether a code is in the frame. Its decoder needs
	 * quirc, which Debian's OpenCV 4.6 is built without (it finds a code and returns no text),
	 * so the text comes from OpenCV's other QR reader, contrib's wechat_qrcode (its ZXing
	 * decoder; without its two CNN models, which no package ships, it uses its own
	 * finder-pattern detector). */
	std::vector<cv::Point2f> corners;
	std::string text;
	bool found = false;
	try {
		found = cv::QRCodeDetector().detect(grey, corners);
		cv::wechat_qrcode::WeChatQRCode reader;
		for (const std::string &t : reader.detectAndDecode(grey))
			if (!t.empty()) {
				text = t;
				found = true;
				break;
			}
	} catch (const cv::Exception &e) {
		r.status = {StatusCode::Internal, std::string("QR detector: ") + e.what()};
		return r;
	}
	if (text.empty()) {
		r.status = {StatusCode::NotFound,
		    !found ? "no QR code in the camera's frame"
			   : "a QR code is in the frame but could not be read: "
			     "hold the label still, flat and closer"};
		return r;
	}
	r.text = text;
	r.status = parseLabel(text, r.fields);
	return r;
}

QrMatrix encodeQr(const std::string &text)
{
	QrMatrix q;
	cv::QRCodeEncoder::Params p;
	p.correction_level = cv::QRCodeEncoder::CORRECT_LEVEL_M;
	p.mode = cv::QRCodeEncoder::MODE_BYTE;
	cv::Mat img;
	try {
		cv::Ptr<cv::QRCodeEncoder> enc = cv::QRCodeEncoder::create(p);
		enc->encode(text, img);
	} catch (const cv::Exception &e) {
		q.status = {StatusCode::BadInput,
		    std::string("the label does not fit a QR code: ") + e.what()};
		return q;
	}
	if (img.empty() || img.type() != CV_8UC1) {
		q.status = {StatusCode::BadInput, "the label does not fit a QR code"};
		return q;
	}
	/* The encoder's image may have a border and several pixels a module: the symbol is the dark
	 * pixels' bounding box (the finder patterns take three corners), the module the top-left
	 * finder's 7th of its width. */
	int x0 = img.cols, y0 = img.rows, x1 = -1, y1 = -1;
	for (int y = 0; y < img.rows; ++y)
		for (int x = 0; x < img.cols; ++x)
			if (img.at<uint8_t>(y, x) < 128) {
				x0 = std::min(x0, x), x1 = std::max(x1, x);
				y0 = std::min(y0, y), y1 = std::max(y1, y);
			}
	int finder = 0;
	while (x0 + finder <= x1 && img.at<uint8_t>(y0, x0 + finder) < 128)
		++finder;
	if (x1 < 0 || finder % 7 != 0 || (x1 - x0 + 1) != (y1 - y0 + 1)
	    || (x1 - x0 + 1) % (finder / 7) != 0) {
		q.status = {StatusCode::Internal, "the QR encoder's image is not a QR symbol"};
		return q;
	}
	const int px = finder / 7;
	q.size = (x1 - x0 + 1) / px;
	q.dark.resize(static_cast<size_t>(q.size) * q.size);
	for (int y = 0; y < q.size; ++y)
		for (int x = 0; x < q.size; ++x)
			q.dark[static_cast<size_t>(y) * q.size + x]
			    = img.at<uint8_t>(y0 + y * px + px / 2, x0 + x * px + px / 2) < 128;
	return q;
}

LabelSheet labelSheetSvg(const std::vector<FindRecord> &labels)
{
	LabelSheet sheet;
	if (labels.empty() || labels.size() > static_cast<size_t>(kLabelsPerSheet)) {
		sheet.status = {StatusCode::InvalidArgument,
		    "a sheet takes 1 to " + std::to_string(kLabelsPerSheet) + " labels"};
		return sheet;
	}
	constexpr double kPageW = 210, kPageH = 297, kW = 70, kH = 297.0 / 7, kQr = 27;
	std::ostringstream s;
	s.setf(std::ios::fixed);
	s.precision(3);
	s << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
	  << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << kPageW << "mm\" height=\""
	  << kPageH << "mm\" viewBox=\"0 0 " << kPageW << " " << kPageH << "\">\n"
	  << "<rect width=\"" << kPageW << "\" height=\"" << kPageH << "\" fill=\"#fff\"/>\n";
	for (size_t i = 0; i < labels.size(); ++i) {
		const FindRecord &l = labels[i];
		if (valueOf(l, "find").empty()) {
			sheet.status = {StatusCode::InvalidArgument,
			    "label " + std::to_string(i + 1) + " has no find number"};
			return sheet;
		}
		json j = json::object();
		for (const auto &[k, v] : l)
			j[k] = v;
		FindRecord checked;
		if (Status st = recordFieldsFromJson(j, checked); !st.ok()) {
			sheet.status = {StatusCode::InvalidArgument,
			    "label " + std::to_string(i + 1) + ": " + st.message()};
			return sheet;
		}
		const std::string text = formatLabel(l);
		const QrMatrix q = encodeQr(text);
		if (!q.status.ok()) {
			sheet.status = {q.status.code(),
			    "label " + std::to_string(i + 1) + ": " + q.status.message()};
			return sheet;
		}
		const double x = (i % 3) * kW, y = static_cast<double>(i / 3) * kH;
		const double module = kQr / (q.size + 8); // 4 modules of quiet zone each side
		const double qx = x + 2 + 4 * module, qy = y + (kH - kQr) / 2 + 4 * module;
		s << "<g id=\"label-" << (i + 1) << "\">\n"
		  << "<rect x=\"" << x + 0.5 << "\" y=\"" << y + 0.5 << "\" width=\"" << kW - 1
		  << "\" height=\"" << kH - 1
		  << "\" fill=\"none\" stroke=\"#bbb\" stroke-width=\"0.2\" stroke-dasharray=\"1 "
		     "1\"/>\n"
		  << "<path fill=\"#000\" shape-rendering=\"crispEdges\" data-text=\""
		  << xmlEscape(text) << "\" d=\"";
		for (int my = 0; my < q.size; ++my)
			for (int mx = 0; mx < q.size; ++mx)
				if (q.at(mx, my))
					s << "M" << qx + mx * module << " " << qy + my * module
					  << "h" << module << "v" << module << "h" << -module
					  << "z";
		s << "\"/>\n";
		const double tx = x + 2 + kQr + 1.5;
		double ty = y + 9;
		s << "<text x=\"" << tx << "\" y=\"" << ty
		  << "\" font-family=\"sans-serif\" font-size=\"5\" font-weight=\"bold\">"
		  << xmlEscape(printable(valueOf(l, "find"), 12)) << "</text>\n";
		for (const char *f : {"site", "trench", "context", "material"}) {
			const std::string v = valueOf(l, f);
			if (v.empty())
				continue;
			ty += 5.5;
			s << "<text x=\"" << tx << "\" y=\"" << ty
			  << "\" font-family=\"sans-serif\" font-size=\"3\">" << f << ": "
			  << xmlEscape(printable(v, 18)) << "</text>\n";
		}
		s << "</g>\n";
	}
	s << "</svg>\n";
	sheet.svg = s.str();
	return sheet;
}

} // namespace relicscan::station
