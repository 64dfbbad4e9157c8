#pragma once
// A general PLY 1.0 parser (ascii, binary_little_endian, binary_big_endian) shared by the point
// cloud reader (pipeline/io/point_cloud_io.cpp) and the mesh reader (pipeline/sim/mesh.cpp).
// It parses the header into elements and properties, then walks the body element by element,
// handing each row's scalar and list values (converted to double) to a callback. Every read is
// bounds-checked; errors are io::FormatError naming the file, the element and the row.

#include <cstddef>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/io/point_cloud_io.h"

namespace gmmx::io::ply {

enum class Format { Ascii, BinaryLittleEndian, BinaryBigEndian };

/// The eight PLY scalar types (both the classic and the sized spellings are accepted).
enum class Type { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

/// Parses a PLY type name ("char", "uchar", "int8", ..., "float", "float32", "double", "float64");
/// returns false for an unknown one.
bool parse_type(std::string_view name, Type* out);
std::size_t type_size(Type t);

struct Property {
  std::string name;
  Type type = Type::Float32;  ///< item type (of the list items for a list)
  bool is_list = false;
  Type count_type = Type::UInt8;  ///< for lists
};

struct Element {
  std::string name;
  std::size_t count = 0;
  std::vector<Property> properties;
  /// Index of the property called `name`, or -1.
  int find(std::string_view name) const;
};

struct Header {
  Format format = Format::Ascii;
  std::vector<Element> elements;
  std::size_t body_offset = 0;  ///< byte offset of the first body byte in the file data
  /// Index of the element called `name`, or -1.
  int find(std::string_view name) const;
};

/// Parses the header of `data` (the whole file). `file` names the file in error messages.
Header parse_header(std::string_view data, const std::string& file);

/// One row of an element: scalars[p] is property p's value (for scalar properties), lists[p]
/// property p's items (for list properties). Both vectors are indexed by property and reused.
using RowFn = std::function<void(std::size_t element_index, std::size_t row, const std::vector<double>& scalars,
                                 const std::vector<std::vector<double>>& lists)>;

/// Walks the whole body in element order, calling `fn` for every row of every element whose
/// `wanted(element_index)` is true (other elements are parsed and skipped; an element after the
/// last wanted one is not read at all). Throws FormatError on truncated or malformed data or, when
/// everything was read, on trailing data.
void read_body(std::string_view data, const Header& header, const std::string& file,
               const std::function<bool(std::size_t)>& wanted, const RowFn& fn);

}  // namespace gmmx::io::ply
