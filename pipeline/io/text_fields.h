#pragma once
// Tokenising the text formats (PCD and PLY headers, XYZ, OBJ, pose files, scan lists).

#include <string_view>
#include <vector>

namespace gmmx::io {

/// The fields of one text line, split at spaces, tabs and carriage returns (and commas if `commas`);
/// empty fields are skipped.
std::vector<std::string_view> split_fields(std::string_view line, bool commas = false);

/// Parses the whole of s as a double (std::from_chars, so locale-independent; a leading '+' is
/// allowed). False for an empty string, trailing characters or a value out of range. NaN and inf
/// parse: callers decide whether they are valid.
bool parse_double(std::string_view s, double* v);

}  // namespace gmmx::io
