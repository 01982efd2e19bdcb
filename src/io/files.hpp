#pragma once
// Small file helpers of the writers.
#include <string>

namespace ghostflip::io {

/// Writes text to path through path.tmp and a rename, so a reader never sees
/// a half-written file. Throws std::runtime_error.
void write_atomically(const std::string& path, const std::string& text);

/// s with &, <, > and " as XML entities (for attribute values and text).
std::string xml_escape(const std::string& s);

}  // namespace ghostflip::io
