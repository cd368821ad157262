#pragma once

#include <array>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "relicscan/common/status.h"

namespace relicscan::sl
{
struct Image;
}

namespace relicscan::station
{

/*
 * The find's identity: what a scan is of (docs/archive.md, "The find's record").
 *
 *   <state>/scans/<id>/find.json   {"record": {...}, "original": {...}, "created": ISO,
 *                                   "log": [{"at", "by", "field", "old", "new"}, ...]}
 *   <state>/last_record.json        the last site, trench and operator (the next scan's defaults)
 *
 * find.json is one of the scan's files: its manifest.json lists it with its size and SHA-256, and
 * a BagIt bag carries it (and the record's fields in bag-info.txt). An edit never loses what was
 * there: the log keeps every change (who, when, the old and the new value) and "original" the
 * record as the scan was stored. An edit is crash-safe: find.json.next is written (fsynced), then
 * manifest.json is replaced (its entry for find.json names the new file's checksum: the commit
 * point), then find.json.next is renamed over find.json; recoverRecordEdits() finishes or undoes
 * one that a crash interrupted.
 */

/* The record's fields in their order (JSON names; "find" is the find number). */
inline constexpr std::array<const char *, 7> kRecordFields
    = {"site", "trench", "context", "find", "material", "operator", "notes"};
/* The most characters (UTF-8 code points) a field takes: notes 2000, the others 120. */
size_t recordFieldLimit(std::string_view field);
bool isRecordField(std::string_view field);

/* field -> value; a field absent is empty. */
using FindRecord = std::map<std::string, std::string>;

/* The fields of a JSON object that are record fields, checked (strings, within their limits, no
 * control characters but a newline or tab in notes). Other keys are left to the caller. The
 * first bad field as one line ("context is longer than 120 characters"). */
Status recordFieldsFromJson(const nlohmann::json &object, FindRecord &out);
/* Every field, "" for an absent one. */
nlohmann::json recordJson(const FindRecord &record);

struct RecordFile {
	FindRecord record, original;
	std::string created;
	nlohmann::json log = nlohmann::json::array();
	bool present = false; // the scan has a find.json (scans stored before the record had none)
};

inline constexpr const char *kRecordFileName = "find.json";

/* Writes find.json of a new scan into its staging folder (before StagedScan::commit, which lists it
 * in the manifest). */
Status writeNewRecord(
    const std::filesystem::path &folder, const FindRecord &record, const std::string &createdIso);
/* The record of a stored scan (present = false and empty fields when it has none). */
Status readRecord(const std::filesystem::path &scanDir, RecordFile &out);
nlohmann::json recordFileJson(const RecordFile &file);

/* Sets the given fields of a stored scan's record ("" clears one), logging each change (by: who;
 * at: ISO time) and rewriting find.json and the manifest's entry for it, crash-safe. Fields whose
 * value is already the given one are not logged; no change writes nothing. Thread-safe. */
Status editRecord(const std::filesystem::path &scanDir, const FindRecord &changes,
    const std::string &by, const std::string &atIso, RecordFile &out);
/* Finishes or undoes an edit a crash interrupted in any scan under scansDir, and removes the
 * temporary files of one. Returns how many scans it touched. */
int recoverRecordEdits(const std::filesystem::path &scansDir);

/* The last site, trench and operator (from <state>/last_record.json; empty when none). */
FindRecord loadLastUsed(const std::filesystem::path &stateDir);
/* Remembers the non-empty site, trench and operator of record (temporary name, fsync, rename). */
Status saveLastUsed(const std::filesystem::path &stateDir, const FindRecord &record);

/*
 * The bag's label: a QR code whose text is
 *
 *   RSFIND1;site=<v>;trench=<v>;context=<v>;find=<v>[;material=<v>]
 *
 * UTF-8, fields in any order, each at most once; in a value '%', ';', '=' and control characters
 * are written %XX (two hex digits). Only site, trench, context, find and material may appear.
 */
inline constexpr const char *kLabelPrefix = "RSFIND1";
bool isLabelField(std::string_view field);
std::string formatLabel(const FindRecord &fields);
/* The fields of a label text, or why it is not one. */
Status parseLabel(std::string_view text, FindRecord &out);

struct LabelRead {
	Status status; // NotFound: no QR code in the frame; BadInput: a code, not a find label
	std::string text; // what the code says (when one was decoded)
	FindRecord fields; // the label's fields
};
/* Finds and decodes a QR code in a camera frame (grey or RGB; OpenCV's QRCodeDetector) and reads
 * it as a find label. */
LabelRead readLabelFromImage(const sl::Image &frame);

/* The QR code of a text as modules (true = dark), size x size, without the quiet zone; empty with
 * the reason when the text does not fit (OpenCV's QRCodeEncoder). */
struct QrMatrix {
	Status status;
	int size = 0;
	std::vector<bool> dark;
	bool at(int x, int y) const { return dark[static_cast<size_t>(y) * size + x]; }
};
QrMatrix encodeQr(const std::string &text);

/* A printable sheet of find labels as SVG (A4, millimetres): 3 x 7 labels of 70 x 42.4 mm, each
 * the QR code of formatLabel() (27 mm with its quiet zone) beside the fields in print. At most
 * 21 labels a sheet. */
struct LabelSheet {
	Status status;
	std::string svg;
};
inline constexpr int kLabelsPerSheet = 21;
LabelSheet labelSheetSvg(const std::vector<FindRecord> &labels);

} // namespace relicscan::station
