#pragma once
// Reading a scene's TOML: the file, its profile and the command-line
// overrides merged into one document, read table by table by the modules
// that own the keys. Every key is validated where it is read and reported as
// "file: key 'a.b': expected ..., got ..."; a key present but never read is an
// error. The same reading code, run on a document in help mode, lists every
// key with its meaning, default and range (ghostflip --help-scene), so the
// help cannot drift from the code.
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "src/core/error.hpp"
#include "src/core/vec3.hpp"

namespace ghostflip::config {

/// A closed or half-open range [lo, hi] / (lo, hi] of accepted numbers.
struct Range {
  double lo = -1e300, hi = 1e300;
  bool lo_open = false;
};
/// (lo, hi]: positive up to hi.
inline Range positive(double hi) {
  return {0, hi, true};
}

class Document;

/// A view of one TOML table of a document (or, in help mode, of where it
/// would be). Reading a key marks it used. Not collective.
class Table {
 public:
  /// The value of `key`, or `def` when absent (no def: the key is
  /// required); bad type or range: an error.
  double number(const char* key, std::optional<double> def, Range r, const char* doc) const;
  long long integer(const char* key, long long def, long long lo, long long hi, const char* doc) const;
  bool boolean(const char* key, bool def, const char* doc) const;
  /// allowed non-empty: the value must be one of them.
  std::string string(const char* key, const std::string& def, const char* doc,
                     const std::vector<std::string>& allowed = {}) const;
  /// def empty: the key is required.
  core::Vec3 vec3(const char* key, std::optional<core::Vec3> def, const char* doc, Range r = {}) const;
  core::Index3 index3(const char* key, std::optional<core::Index3> def, long long lo, long long hi,
                      const char* doc) const;
  /// An array of strings, each among `allowed` when that is given.
  std::vector<std::string> strings(const char* key, const char* doc, const std::vector<std::string>& allowed = {},
                                   const std::string& allowed_text = "") const;
  /// A sub-table [path.key], or none when absent (in help mode always one).
  std::optional<Table> table(const char* key, const char* doc) const;
  /// The elements of an array of tables [[path.key]]; element e reads as key[e].
  std::vector<Table> tables(const char* key, const char* doc) const;
  bool has(const char* key) const;

  /// Stops with "file: key 'path.key': expected <expected>, got <value>"
  /// (the value when the key is present).
  [[noreturn]] void fail(const std::string& key, const std::string& expected) const;
  /// Stops with "file: key 'path.key': <message>".
  [[noreturn]] void error(const std::string& key, const std::string& message) const;
  /// fail() unless ok; nothing in help mode (cross-checks of values).
  void require(bool ok, const std::string& key, const std::string& expected) const;
  /// True on a help-mode document: values are the defaults.
  bool describing() const;
  /// "path.key" ("key" at the top; the table's own path for an empty key).
  std::string path(const std::string& key) const;
  /// This table's own path ("solid.box[0]"; empty for the top).
  const std::string& name() const { return path_; }
  const std::string& file() const;

 private:
  friend class Document;
  // The TOML objects are toml++'s table and node, kept opaque here so that
  // the modules reading their keys do not compile the TOML parser.
  Table(Document* doc, const void* t, std::string path) : doc_(doc), t_(t), path_(std::move(path)) {}
  const void* get(const char* key) const;
  void help(const char* key, const std::string& def, const std::string& range, const char* doc) const;
  Document* doc_;
  const void* t_;  ///< the toml::table; null in help mode and for absent tables
  std::string path_;
};

/// The scene as the run sees it. Not collective: every rank reads the file.
class Document {
 public:
  /// Reads `file`, applies the profile (`profile = "<name>"` in the file or
  /// on the command line: the keys of [profiles.<name>] replace the scene's)
  /// and then the overrides ("dotted.key=value", the value TOML; a bare word
  /// is a string). Throws core::InputError.
  Document(const std::string& file, const std::vector<std::string>& overrides);
  /// The same from the file's text (a checkpoint stores it); `file` names it
  /// in messages.
  /// builtin: profiles every scene has (name, TOML text of the table), used
  /// where the file has no [profiles.<name>] of its own.
  Document(const std::string& file, const std::string& text, const std::vector<std::string>& overrides,
           const std::vector<std::pair<std::string, std::string>>& builtin = {});
  /// A help-mode document: reads nothing, records every key read from it.
  Document();
  ~Document();
  Document(const Document&) = delete;
  Document& operator=(const Document&) = delete;

  Table root();
  /// Every key present but never read: an error naming it.
  void check_unknown() const;
  /// The document after profile and overrides, as TOML (stored in outputs).
  std::string resolved() const;
  /// The profile applied, empty for none.
  const std::string& profile() const { return profile_; }
  /// Every [profiles.<name>] of the file, then the built-in ones it does not define.
  const std::vector<std::string>& profiles() const { return profiles_; }
  /// Help mode: one line per key read, in reading order.
  const std::vector<std::string>& help_lines() const { return help_; }
  const std::string& file() const { return file_; }

 private:
  friend class Table;
  std::string file_, profile_;
  std::vector<std::string> profiles_;
  struct Root;  // the toml::table
  std::unique_ptr<Root> root_;
  std::vector<std::string> used_, help_;
  bool describing_ = false;
};

/// The text of a scene file. Throws core::InputError (missing, a folder).
std::string read_scene_text(const std::string& file);

/// Shortest text that reads back as v ("0.1", not "0.10000000000000001").
std::string format_number(double v);

}  // namespace ghostflip::config
