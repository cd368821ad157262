/* A PLY reader written for speed and for clear messages on bad files: PCL's reader goes through
 * per-property callbacks and says little about truncated data. Reads the vertex element only. */
#include "ply_reader.h"

#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <sstream>

#include "relicscan/common/parallel.h"

namespace relicscan::cloud {

namespace {

enum class PlyType { Int8, Uint8, Int16, Uint16, Int32, Uint32, Float32, Float64, Invalid };

PlyType parseType(const std::string &name)
{
	if (name == "char" || name == "int8")
		return PlyType::Int8;
	if (name == "uchar" || name == "uint8")
		return PlyType::Uint8;
	if (name == "short" || name == "int16")
		return PlyType::Int16;
	if (name == "ushort" || name == "uint16")
		return PlyType::Uint16;
	if (name == "int" || name == "int32")
		return PlyType::Int32;
	if (name == "uint" || name == "uint32")
		return PlyType::Uint32;
	if (name == "float" || name == "float32")
		return PlyType::Float32;
	if (name == "double" || name == "float64")
		return PlyType::Float64;
	return PlyType::Invalid;
}

size_t typeSize(PlyType t)
{
	switch (t) {
	case PlyType::Int8:
	case PlyType::Uint8:
		return 1;
	case PlyType::Int16:
	case PlyType::Uint16:
		return 2;
	case PlyType::Int32:
	case PlyType::Uint32:
	case PlyType::Float32:
		return 4;
	case PlyType::Float64:
		return 8;
	case PlyType::Invalid:
		break;
	}
	return 0;
}

struct Property {
	std::string name;
	PlyType type = PlyType::Invalid;
	bool isList = false;
	PlyType countType = PlyType::Invalid;
};

struct Element {
	std::string name;
	size_t count = 0;
	std::vector<Property> properties;
	bool fixedSize() const
	{
		for (const auto &p : properties)
			if (p.isList)
				return false;
		return true;
	}
	size_t stride() const
	{
		size_t s = 0;
		for (const auto &p : properties)
			s += typeSize(p.type);
		return s;
	}
};

template<typename T>
T loadRaw(const char *p, bool swap)
{
	T v;
	std::memcpy(&v, p, sizeof(T));
	if (swap) {
		if constexpr (sizeof(T) == 2) {
			uint16_t u;
			std::memcpy(&u, &v, 2);
			u = __builtin_bswap16(u);
			std::memcpy(&v, &u, 2);
		} else if constexpr (sizeof(T) == 4) {
			uint32_t u;
			std::memcpy(&u, &v, 4);
			u = __builtin_bswap32(u);
			std::memcpy(&v, &u, 4);
		} else if constexpr (sizeof(T) == 8) {
			uint64_t u;
			std::memcpy(&u, &v, 8);
			u = __builtin_bswap64(u);
			std::memcpy(&v, &u, 8);
		}
	}
	return v;
}

double loadBinary(const char *p, PlyType t, bool swap)
{
	switch (t) {
	case PlyType::Int8:
		return static_cast<int8_t>(*p);
	case PlyType::Uint8:
		return static_cast<uint8_t>(*p);
	case PlyType::Int16:
		return loadRaw<int16_t>(p, swap);
	case PlyType::Uint16:
		return loadRaw<uint16_t>(p, swap);
	case PlyType::Int32:
		return loadRaw<int32_t>(p, swap);
	case PlyType::Uint32:
		return loadRaw<uint32_t>(p, swap);
	case PlyType::Float32:
		return loadRaw<float>(p, swap);
	case PlyType::Float64:
		return loadRaw<double>(p, swap);
	case PlyType::Invalid:
		break;
	}
	return 0.0;
}

/* Colour channels stored as float/double are 0..1; integer ones 0..255 (ushort: 0..65535). */
uint8_t toColor(double v, PlyType t)
{
	double scaled = v;
	if (t == PlyType::Float32 || t == PlyType::Float64)
		scaled = v * 255.0;
	else if (t == PlyType::Uint16 || t == PlyType::Int16)
		scaled = v / 257.0;
	if (!(scaled >= 0.0))
		return 0;
	return static_cast<uint8_t>(std::min(255.0, std::round(scaled)));
}

int findProperty(const Element &e, std::initializer_list<const char *> names)
{
	for (const char *n : names)
		for (size_t i = 0; i < e.properties.size(); i++)
			if (e.properties[i].name == n && !e.properties[i].isList)
				return static_cast<int>(i);
	return -1;
}

const char *skipSpace(const char *p, const char *end)
{
	while (p < end && (*p == ' ' || *p == '\t' || *p == '\r'))
		p++;
	return p;
}

} // namespace

namespace {

struct PlyLayout {
	std::vector<Element> elements;
	size_t vertexElement = 0;
	bool ascii = false, swap = false;
};

/* The vertices, from p on; p is left after them. */
Status readPlyVertices(std::string_view data, PlyContents &out, const char *&pOut, PlyLayout &layout);

/* The faces after the vertices (from p on): triangles, polygons fanned. */
Status readPlyFaces(const char *p, const char *end, const PlyLayout &layout, PlyContents &out)
{
	const auto &elements = layout.elements;
	for (size_t i = layout.vertexElement + 1; i < elements.size(); i++) {
		const Element &e = elements[i];
		int listIndex = -1;
		for (size_t k = 0; k < e.properties.size(); k++)
			if (e.properties[k].isList &&
			    (e.properties[k].name == "vertex_indices" || e.properties[k].name == "vertex_index"))
				listIndex = static_cast<int>(k);
		const bool faces = e.name == "face" && listIndex >= 0;
		if (faces)
			out.triangles.reserve(out.triangles.size() + e.count);
		std::vector<double> corners;
		for (size_t item = 0; item < e.count; item++) {
			if (layout.ascii) {
				const char *nl = static_cast<const char *>(std::memchr(p, '\n', end - p));
				const char *le = nl ? nl : end;
				if (p >= end)
					return {StatusCode::BadInput, "PLY data is truncated in element '" + e.name + "'"};
				if (faces) {
					/* Properties before the list are single numbers. */
					const char *q = p;
					for (int k = 0; k <= listIndex; k++) {
						q = skipSpace(q, le);
						double v = 0;
						auto [r, ec] = std::from_chars(q, le, v);
						if (ec != std::errc())
							return {StatusCode::BadInput, "PLY face " + std::to_string(item) + " is malformed"};
						q = r;
						if (k == listIndex) {
							const size_t n = static_cast<size_t>(v);
							corners.resize(n);
							for (size_t c = 0; c < n; c++) {
								q = skipSpace(q, le);
								auto [r2, ec2] = std::from_chars(q, le, corners[c]);
								if (ec2 != std::errc())
									return {StatusCode::BadInput, "PLY face " + std::to_string(item) + " is malformed"};
								q = r2;
							}
						}
					}
				}
				p = nl ? nl + 1 : end;
			} else {
				for (size_t k = 0; k < e.properties.size(); k++) {
					const Property &prop = e.properties[k];
					size_t items = 1;
					if (prop.isList) {
						if (end - p < static_cast<ptrdiff_t>(typeSize(prop.countType)))
							return {StatusCode::BadInput, "PLY data is truncated in element '" + e.name + "'"};
						items = static_cast<size_t>(loadBinary(p, prop.countType, layout.swap));
						p += typeSize(prop.countType);
					}
					const size_t bytes = items * typeSize(prop.type);
					if (end - p < static_cast<ptrdiff_t>(bytes))
						return {StatusCode::BadInput, "PLY data is truncated in element '" + e.name + "'"};
					if (faces && static_cast<int>(k) == listIndex) {
						corners.resize(items);
						for (size_t c = 0; c < items; c++)
							corners[c] = loadBinary(p + c * typeSize(prop.type), prop.type, layout.swap);
					}
					p += bytes;
				}
			}
			if (!faces)
				continue;
			for (size_t c = 2; c < corners.size(); c++) {
				const double a = corners[0], b = corners[c - 1], d = corners[c];
				if (!(a >= 0 && b >= 0 && d >= 0 && a < out.vertexCount && b < out.vertexCount && d < out.vertexCount))
					return {StatusCode::BadInput, "PLY face " + std::to_string(item) +
									      " refers to a vertex that does not exist"};
				out.triangles.push_back({static_cast<uint32_t>(a), static_cast<uint32_t>(b), static_cast<uint32_t>(d)});
			}
		}
	}
	return {};
}

} // namespace

Status readPly(std::string_view data, PlyContents &out)
{
	const char *p = nullptr;
	PlyLayout layout;
	if (Status s = readPlyVertices(data, out, p, layout); !s.ok())
		return s;
	return readPlyFaces(p, data.data() + data.size(), layout, out);
}

namespace {

/* The header: the elements and their properties, the format; bodyStart is the first byte after
 * end_header's line. */
Status parsePlyHeader(std::string_view data, PlyLayout &layout, size_t &bodyStart)
{
	if (data.size() < 4 || data.substr(0, 3) != "ply")
		return {StatusCode::BadInput, "not a PLY file (no 'ply' magic)"};
	size_t headerEnd = data.find("end_header");
	if (headerEnd == std::string_view::npos)
		return {StatusCode::BadInput, "PLY header has no end_header"};
	bodyStart = data.find('\n', headerEnd);
	if (bodyStart == std::string_view::npos)
		bodyStart = data.size();
	else
		bodyStart++;

	std::istringstream header{std::string(data.substr(0, headerEnd))};
	std::string line;
	std::vector<Element> elements;
	enum class Format { None, Ascii, BinaryLe, BinaryBe } format = Format::None;
	int lineNo = 0;
	while (std::getline(header, line)) {
		lineNo++;
		if (!line.empty() && line.back() == '\r')
			line.pop_back();
		std::istringstream ls(line);
		std::string word;
		ls >> word;
		if (word.empty() || word == "ply" || word == "comment" || word == "obj_info")
			continue;
		if (word == "format") {
			std::string f;
			ls >> f;
			if (f == "ascii")
				format = Format::Ascii;
			else if (f == "binary_little_endian")
				format = Format::BinaryLe;
			else if (f == "binary_big_endian")
				format = Format::BinaryBe;
			else
				return {StatusCode::BadInput, "PLY format '" + f + "' is unknown"};
		} else if (word == "element") {
			Element e;
			long long count = -1;
			ls >> e.name >> count;
			if (e.name.empty() || count < 0)
				return {StatusCode::BadInput,
					"PLY header line " + std::to_string(lineNo) + " is a malformed element"};
			e.count = static_cast<size_t>(count);
			elements.push_back(std::move(e));
		} else if (word == "property") {
			if (elements.empty())
				return {StatusCode::BadInput, "PLY property before any element"};
			Property p;
			std::string t;
			ls >> t;
			if (t == "list") {
				std::string ct, vt;
				ls >> ct >> vt >> p.name;
				p.isList = true;
				p.countType = parseType(ct);
				p.type = parseType(vt);
				if (p.countType == PlyType::Invalid || p.type == PlyType::Invalid)
					return {StatusCode::BadInput,
						"PLY list property '" + p.name + "' has an unknown type"};
			} else {
				p.type = parseType(t);
				ls >> p.name;
				if (p.type == PlyType::Invalid)
					return {StatusCode::BadInput, "PLY property '" + p.name +
									      "' has unknown type '" + t + "'"};
			}
			elements.back().properties.push_back(std::move(p));
		} else {
			return {StatusCode::BadInput, "PLY header line " + std::to_string(lineNo) +
							      " is not understood: '" + line + "'"};
		}
	}
	if (format == Format::None)
		return {StatusCode::BadInput, "PLY header has no format line"};

	size_t vertexElement = elements.size();
	for (size_t i = 0; i < elements.size(); i++)
		if (elements[i].name == "vertex") {
			vertexElement = i;
			break;
		}
	if (vertexElement == elements.size())
		return {StatusCode::BadInput, "PLY file has no vertex element"};
	layout.elements = std::move(elements);
	layout.vertexElement = vertexElement;
	layout.ascii = format == Format::Ascii;
	layout.swap = (format == Format::BinaryBe) != (std::endian::native == std::endian::big);
	return {};
}

/* Which of the vertex element's properties are x, y, z, the colour and the normal. */
struct VertexColumns {
	int ix = -1, iy = -1, iz = -1, ir = -1, ig = -1, ib = -1, inx = -1, iny = -1, inz = -1;
	bool hasColor = false, hasNormal = false;
};

VertexColumns findVertexColumns(const Element &ve)
{
	VertexColumns c;
	c.ix = findProperty(ve, {"x"});
	c.iy = findProperty(ve, {"y"});
	c.iz = findProperty(ve, {"z"});
	c.ir = findProperty(ve, {"red", "r", "diffuse_red"});
	c.ig = findProperty(ve, {"green", "g", "diffuse_green"});
	c.ib = findProperty(ve, {"blue", "b", "diffuse_blue"});
	c.hasColor = c.ir >= 0 && c.ig >= 0 && c.ib >= 0;
	c.inx = findProperty(ve, {"nx", "normal_x"});
	c.iny = findProperty(ve, {"ny", "normal_y"});
	c.inz = findProperty(ve, {"nz", "normal_z"});
	c.hasNormal = c.inx >= 0 && c.iny >= 0 && c.inz >= 0;
	return c;
}

/* Vertex v from the values of its properties. */
void storeVertex(const Element &ve, const VertexColumns &c, const std::vector<double> &values, size_t v,
		 PlyContents &out)
{
	out.points[v] = Eigen::Vector3f(float(values[c.ix]), float(values[c.iy]), float(values[c.iz]));
	if (c.hasColor)
		out.colors[v] = {toColor(values[c.ir], ve.properties[c.ir].type),
				 toColor(values[c.ig], ve.properties[c.ig].type),
				 toColor(values[c.ib], ve.properties[c.ib].type)};
	if (c.hasNormal)
		out.normals[v] = Eigen::Vector3f(float(values[c.inx]), float(values[c.iny]), float(values[c.inz]));
}

/* ASCII: the elements before the vertices skipped (one line per item), then the vertices. */
Status readAsciiVertices(const char *p, const char *end, const PlyLayout &layout, const VertexColumns &cols,
			 PlyContents &out, const char *&pOut)
{
	const Element &ve = layout.elements[layout.vertexElement];
	size_t skipLines = 0;
	for (size_t i = 0; i < layout.vertexElement; i++)
		skipLines += layout.elements[i].count;
	for (size_t i = 0; i < skipLines; i++) {
		const char *nl = static_cast<const char *>(std::memchr(p, '\n', end - p));
		if (!nl)
			return {StatusCode::BadInput, "PLY data is truncated before the vertices"};
		p = nl + 1;
	}
	const size_t nProps = ve.properties.size();
	std::vector<double> values(nProps);
	for (size_t v = 0; v < ve.count; v++) {
		for (size_t k = 0; k < nProps; k++) {
			const Property &prop = ve.properties[k];
			size_t items = 1;
			if (prop.isList) {
				p = skipSpace(p, end);
				double n = 0;
				auto [q, ec] = std::from_chars(p, end, n);
				if (ec != std::errc())
					return {StatusCode::BadInput,
						"PLY data is truncated or malformed at vertex " + std::to_string(v)};
				p = q;
				items = static_cast<size_t>(n);
			}
			for (size_t it = 0; it < items; it++) {
				p = skipSpace(p, end);
				while (p < end && *p == '\n' && k == 0 && it == 0)
					p = skipSpace(p + 1, end);
				double x = 0;
				auto [q, ec] = std::from_chars(p, end, x);
				if (ec != std::errc()) {
					/* from_chars does not take "nan"/"inf" spelt in every way. */
					if (p < end && (*p == 'n' || *p == 'N' || *p == 'i' || *p == 'I' || *p == '-' ||
							*p == '+')) {
						char *e2 = nullptr;
						std::string tok(p, std::min<size_t>(end - p, 32));
						x = std::strtod(tok.c_str(), &e2);
						if (e2 == tok.c_str())
							return {StatusCode::BadInput,
								"PLY data is malformed at vertex " + std::to_string(v)};
						q = p + (e2 - tok.c_str());
					} else {
						return {StatusCode::BadInput, "PLY data is truncated or malformed at vertex " +
										      std::to_string(v) + " of " +
										      std::to_string(ve.count)};
					}
				}
				p = q;
				if (!prop.isList)
					values[k] = x;
			}
		}
		storeVertex(ve, cols, values, v, out);
		/* To the end of the line. */
		const char *nl = static_cast<const char *>(std::memchr(p, '\n', end - p));
		p = nl ? nl + 1 : end;
	}
	pOut = p;
	return {};
}

/* Binary: past the elements before the vertices. */
Status skipBinaryElementsBefore(const char *&p, const char *end, const PlyLayout &layout)
{
	for (size_t i = 0; i < layout.vertexElement; i++) {
		const Element &e = layout.elements[i];
		for (size_t item = 0; item < e.count; item++) {
			for (const auto &prop : e.properties) {
				size_t items = 1;
				if (prop.isList) {
					if (end - p < static_cast<ptrdiff_t>(typeSize(prop.countType)))
						return {StatusCode::BadInput, "PLY data is truncated before the vertices"};
					items = static_cast<size_t>(loadBinary(p, prop.countType, layout.swap));
					p += typeSize(prop.countType);
				}
				size_t bytes = items * typeSize(prop.type);
				if (end - p < static_cast<ptrdiff_t>(bytes))
					return {StatusCode::BadInput, "PLY data is truncated before the vertices"};
				p += bytes;
			}
		}
	}
	return {};
}

/* Binary vertices of a fixed size: the common layout (little endian float x y z first) in
 * chunks on all cores, any other value by value. */
Status readFixedBinaryVertices(const char *p, const char *end, const PlyLayout &layout,
			       const VertexColumns &cols, PlyContents &out, const char *&pOut)
{
	const Element &ve = layout.elements[layout.vertexElement];
	const bool swap = layout.swap;
	const size_t nProps = ve.properties.size();
	const size_t stride = ve.stride();
	const size_t available = static_cast<size_t>(end - p) / stride;
	if (available < ve.count)
		return {StatusCode::BadInput, "PLY data is truncated: the header declares " + std::to_string(ve.count) +
						      " vertices, the file holds " + std::to_string(available)};
	std::vector<size_t> offsets(nProps);
	size_t off = 0;
	for (size_t k = 0; k < nProps; k++) {
		offsets[k] = off;
		off += typeSize(ve.properties[k].type);
	}
	const bool fastXyz = !swap && cols.ix == 0 && cols.iy == 1 && cols.iz == 2 &&
			     ve.properties[0].type == PlyType::Float32 && ve.properties[1].type == PlyType::Float32 &&
			     ve.properties[2].type == PlyType::Float32;
	if (fastXyz) {
		/* Each vertex is independent. */
		const char *base = p;
		const int ir = cols.ir, ig = cols.ig, ib = cols.ib, inx = cols.inx, iny = cols.iny, inz = cols.inz;
		forChunks(ve.count, kPointChunk, [&](size_t begin, size_t end, size_t) {
			for (size_t v = begin; v < end; v++) {
				const char *q = base + v * stride;
				std::memcpy(out.points[v].data(), q, 12);
				if (cols.hasColor) {
					const Property *pr[3] = {&ve.properties[ir], &ve.properties[ig], &ve.properties[ib]};
					const int idx[3] = {ir, ig, ib};
					for (int c = 0; c < 3; c++) {
						if (pr[c]->type == PlyType::Uint8)
							out.colors[v][c] = static_cast<uint8_t>(q[offsets[idx[c]]]);
						else
							out.colors[v][c] = toColor(loadBinary(q + offsets[idx[c]], pr[c]->type, swap),
										   pr[c]->type);
					}
				}
				if (cols.hasNormal)
					out.normals[v] = Eigen::Vector3f(
						float(loadBinary(q + offsets[inx], ve.properties[inx].type, swap)),
						float(loadBinary(q + offsets[iny], ve.properties[iny].type, swap)),
						float(loadBinary(q + offsets[inz], ve.properties[inz].type, swap)));
			}
		});
		pOut = p + ve.count * stride;
		return {};
	}
	std::vector<double> values(nProps);
	for (size_t v = 0; v < ve.count; v++, p += stride) {
		for (size_t k = 0; k < nProps; k++)
			values[k] = loadBinary(p + offsets[k], ve.properties[k].type, swap);
		storeVertex(ve, cols, values, v, out);
	}
	pOut = p;
	return {};
}

/* Binary vertices with a list property (skipped), value by value. */
Status readListBinaryVertices(const char *p, const char *end, const PlyLayout &layout,
			      const VertexColumns &cols, PlyContents &out, const char *&pOut)
{
	const Element &ve = layout.elements[layout.vertexElement];
	const bool swap = layout.swap;
	const size_t nProps = ve.properties.size();
	std::vector<double> values(nProps);
	for (size_t v = 0; v < ve.count; v++) {
		for (size_t k = 0; k < nProps; k++) {
			const Property &prop = ve.properties[k];
			if (prop.isList) {
				if (end - p < static_cast<ptrdiff_t>(typeSize(prop.countType)))
					return {StatusCode::BadInput, "PLY data is truncated at vertex " + std::to_string(v)};
				size_t items = static_cast<size_t>(loadBinary(p, prop.countType, swap));
				p += typeSize(prop.countType);
				size_t bytes = items * typeSize(prop.type);
				if (end - p < static_cast<ptrdiff_t>(bytes))
					return {StatusCode::BadInput, "PLY data is truncated at vertex " + std::to_string(v)};
				p += bytes;
				continue;
			}
			size_t sz = typeSize(prop.type);
			if (end - p < static_cast<ptrdiff_t>(sz))
				return {StatusCode::BadInput, "PLY data is truncated: vertex " + std::to_string(v) + " of " +
								      std::to_string(ve.count)};
			values[k] = loadBinary(p, prop.type, swap);
			p += sz;
		}
		storeVertex(ve, cols, values, v, out);
	}
	pOut = p;
	return {};
}

Status readPlyVertices(std::string_view data, PlyContents &out, const char *&pOut, PlyLayout &layout)
{
	size_t bodyStart = 0;
	if (Status s = parsePlyHeader(data, layout, bodyStart); !s.ok())
		return s;
	const Element &ve = layout.elements[layout.vertexElement];
	if (ve.count == 0)
		return {StatusCode::BadInput, "PLY file has no vertices"};
	const VertexColumns cols = findVertexColumns(ve);
	if (cols.ix < 0 || cols.iy < 0 || cols.iz < 0)
		return {StatusCode::BadInput, "PLY vertices have no x, y, z properties"};
	out.vertexCount = ve.count;
	out.points.resize(ve.count);
	if (cols.hasColor)
		out.colors.resize(ve.count);
	if (cols.hasNormal)
		out.normals.resize(ve.count);

	const char *p = data.data() + bodyStart;
	const char *end = data.data() + data.size();
	if (layout.ascii)
		return readAsciiVertices(p, end, layout, cols, out, pOut);
	if (Status s = skipBinaryElementsBefore(p, end, layout); !s.ok())
		return s;
	if (ve.fixedSize())
		return readFixedBinaryVertices(p, end, layout, cols, out, pOut);
	return readListBinaryVertices(p, end, layout, cols, out, pOut);
}

} // namespace

} // namespace relicscan::cloud
