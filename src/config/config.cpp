#include "src/config/config.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace ghostflip::config {

struct Document::Root {
  toml::table t;
};

namespace {

const toml::table* as_table(const void* t) {
  return static_cast<const toml::table*>(t);
}
const toml::node* as_node(const void* n) {
  return static_cast<const toml::node*>(n);
}

std::string describe(const toml::node& n) {
  if (n.is_table()) return "a table";
  if (n.is_array()) {
    std::string s = "[";
    for (const auto& e : *n.as_array()) s += (s.size() > 1 ? ", " : "") + describe(e);
    return s + "]";
  }
  if (n.is_string()) return "\"" + n.value<std::string>().value() + "\"";
  if (n.is_floating_point() || n.is_integer()) {
    if (n.is_integer()) return std::to_string(n.value<long long>().value());
    return format_number(n.value<double>().value());
  }
  std::ostringstream s;
  n.visit([&](auto&& v) { s << v; });
  return s.str();
}

std::string range_text(Range r) {
  return std::string(r.lo_open ? "(" : "[") + format_number(r.lo) + ", " + format_number(r.hi) + "]";
}

bool in_range(double v, Range r) {
  return std::isfinite(v) && v >= r.lo && v <= r.hi && !(r.lo_open && v == r.lo);
}

void apply_override(toml::table& root, const std::string& file, const std::string& arg) {
  const auto eq = arg.find('=');
  if (eq == std::string::npos || eq == 0)
    throw core::InputError("command line: override '" + arg + "': expected key=value");
  const std::string key = arg.substr(0, eq);
  const std::string value = arg.substr(eq + 1);
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + value);
  } catch (const toml::parse_error&) {
    parsed = toml::table{};  // a bare word (out/x, sharp) is a string
    parsed.insert("v", value);
  }
  toml::table* t = &root;
  std::string rest = key;
  for (auto dot = rest.find('.'); dot != std::string::npos; dot = rest.find('.')) {
    const std::string part = rest.substr(0, dot);
    rest = rest.substr(dot + 1);
    toml::node* n = t->get(part);
    if (!n) {
      t->insert(part, toml::table{});
      n = t->get(part);
    }
    if (!n->is_table())
      throw core::InputError(std::string(file)
                                 .append(": override '")
                                 .append(arg)
                                 .append("': '")
                                 .append(part)
                                 .append("' is not a table in the scene"));
    t = n->as_table();
  }
  if (toml::node* existing = t->get(rest); existing && existing->is_table())
    throw core::InputError(file + ": override '" + arg + "': key '" + key + "' is a table, not a value");
  t->insert_or_assign(rest, *parsed.get("v"));
}

/// Copies the keys of src into dst; tables present in both are merged.
void merge_tables(toml::table& dst, const toml::table& src) {
  for (auto&& [k, v] : src) {
    toml::node* d = dst.get(k.str());
    if (v.is_table() && d && d->is_table())
      merge_tables(*d->as_table(), *v.as_table());
    else
      dst.insert_or_assign(k.str(), v);
  }
}

toml::table parse_text(const std::string& file, const std::string& text) {
  try {
    return toml::parse(text, file);
  } catch (const toml::parse_error& e) {
    std::ostringstream s;
    s << file << ":" << e.source().begin.line << ":" << e.source().begin.column
      << ": not valid TOML: " << e.description();
    throw core::InputError(s.str());
  }
}

/// The profile named in the file or (later, so winning) on the command line.
std::string profile_name(const toml::table& root, const std::string& file, const std::vector<std::string>& overrides) {
  toml::table probe;
  if (const toml::node* n = root.get("profile")) probe.insert("profile", *n);
  for (const auto& o : overrides)
    if (o.rfind("profile=", 0) == 0) apply_override(probe, file, o);
  const toml::node* n = probe.get("profile");
  if (!n) return "";
  const auto v = n->value<std::string>();
  if (!v) throw core::InputError(file + ": key 'profile': expected a profile name (a string), got " + describe(*n));
  return *v;
}

}  // namespace

std::string format_number(double v) {
  char b[64];
  const auto r = std::to_chars(b, b + sizeof b, v);
  return std::string(b, r.ptr);
}

Document::Document() : root_(std::make_unique<Root>()), describing_(true) {}

std::string read_scene_text(const std::string& file) {
  std::error_code ec;
  if (std::filesystem::is_directory(file, ec))
    throw core::InputError(file + ": is a folder, expected a scene file (.toml)");
  std::ifstream in(file, std::ios::binary);
  if (!in) throw core::InputError(file + ": cannot open the scene file");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

Document::Document(const std::string& file, const std::vector<std::string>& overrides)
    : Document(file, read_scene_text(file), overrides) {}

Document::Document(const std::string& file, const std::string& text, const std::vector<std::string>& overrides,
                   const std::vector<std::pair<std::string, std::string>>& builtin)
    : file_(file), root_(std::make_unique<Root>()) {
  toml::table& root = root_->t;
  root = parse_text(file, text);
  profile_ = profile_name(root, file, overrides);
  if (!root.get("profiles")) root.insert("profiles", toml::table{});
  toml::table* profiles = root.get("profiles")->as_table();
  if (!profiles) throw core::InputError(file + ": key 'profiles': expected a table of [profiles.<name>] tables");
  for (auto&& [k, v] : *profiles) profiles_.emplace_back(k.str());
  // The built-in profiles a file does not define itself, as if it did.
  for (const auto& [name, table] : builtin)
    if (!profiles->get(name)) {
      profiles->insert(name, parse_text("(built-in profile " + name + ")", table));
      profiles_.push_back(name);
    }
  const toml::table* all = profiles;
  if (!profile_.empty()) {
    const toml::table* pt = all && all->get(profile_) ? all->get(profile_)->as_table() : nullptr;
    if (!pt) {
      std::string names;
      for (const std::string& n : profiles_) names += (names.empty() ? "" : ", ") + n;
      throw core::InputError(
          file + ": key 'profile': no table [profiles." + profile_ +
          "] in the scene and no built-in profile of that name (profiles: " + (names.empty() ? "none" : names) + ")");
    }
    const toml::table chosen = *pt;
    merge_tables(root, chosen);
  }
  root.erase("profiles");
  for (const auto& o : overrides) apply_override(root, file, o);
}

Document::~Document() = default;

Table Document::root() {
  return Table(this, describing_ ? nullptr : &root_->t, "");
}

void Document::check_unknown() const {
  // Walks the document; arrays of tables name their elements key[e].
  auto walk = [&](auto&& self, const toml::table& t, const std::string& prefix) -> void {
    for (auto&& [k, v] : t) {
      const std::string full = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
      if (std::find(used_.begin(), used_.end(), full) == used_.end())
        throw core::InputError(file_ + ": unknown key '" + full + "' (see ghostflip --help-scene)");
      if (v.is_table()) self(self, *v.as_table(), full);
      if (v.is_array_of_tables()) {
        int e = 0;
        for (const auto& el : *v.as_array()) self(self, *el.as_table(), full + "[" + std::to_string(e++) + "]");
      }
    }
  };
  walk(walk, root_->t, "");
}

std::string Document::resolved() const {
  std::ostringstream s;
  s << root_->t;
  return s.str();
}

// --- Table ---

bool Table::describing() const {
  return doc_->describing_;
}
const std::string& Table::file() const {
  return doc_->file_;
}
std::string Table::path(const std::string& key) const {
  if (key.empty()) return path_;
  return path_.empty() ? key : path_ + "." + key;
}

const void* Table::get(const char* key) const {
  doc_->used_.push_back(path(key));
  return t_ ? as_table(t_)->get(key) : nullptr;
}

bool Table::has(const char* key) const {
  return t_ && as_table(t_)->get(key);
}

void Table::help(const char* key, const std::string& def, const std::string& range, const char* doc) const {
  if (!describing()) return;
  std::string name = path(key);
  std::string line = "  " + name;
  line += std::string(name.size() < 30 ? 30 - name.size() : 1, ' ');
  line += doc;
  // A doc that states its own default (one computed from other keys), or
  // that the key is required, keeps only the range.
  const std::string d = doc;
  std::string extra = d.find("(default") == std::string::npos && d.find("(required") == std::string::npos ? def : "";
  if (!range.empty()) extra += (extra.empty() ? "" : ", ") + range;
  if (!extra.empty()) line += " (" + extra + ")";
  doc_->help_.push_back(line);
}

void Table::fail(const std::string& key, const std::string& expected) const {
  std::string msg = file() + ": key '" + path(key) + "': expected " + expected;
  const toml::node* n = t_ ? as_table(t_)->get(key) : nullptr;
  if (n) msg += ", got " + describe(*n);
  throw core::InputError(msg);
}

void Table::error(const std::string& key, const std::string& message) const {
  throw core::InputError(file() + ": key '" + path(key) + "': " + message);
}

void Table::require(bool ok, const std::string& key, const std::string& expected) const {
  if (!ok && !describing()) fail(key, expected);
}

double Table::number(const char* key, std::optional<double> def, Range r, const char* doc) const {
  help(key, def ? "default " + format_number(*def) : std::string("required"), "in " + range_text(r), doc);
  const toml::node* n = as_node(get(key));
  if (!n) {
    if (!def && !describing()) fail(key, "a number in " + range_text(r) + " (the key is required)");
    return def.value_or(r.lo_open ? r.hi : std::max(r.lo, std::min(r.hi, 0.0)));
  }
  if (!n->is_number()) fail(key, "a number");
  const double v = n->value<double>().value();
  if (!in_range(v, r)) fail(key, "a number in " + range_text(r));
  return v;
}

long long Table::integer(const char* key, long long def, long long lo, long long hi, const char* doc) const {
  const std::string range = "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  help(key, "default " + std::to_string(def), "in " + range, doc);
  const toml::node* n = as_node(get(key));
  if (!n) return def;
  if (!n->is_integer()) fail(key, "an integer");
  const long long v = n->value<long long>().value();
  if (v < lo || v > hi) fail(key, "an integer in " + range);
  return v;
}

bool Table::boolean(const char* key, bool def, const char* doc) const {
  help(key, std::string("default ") + (def ? "true" : "false"), "", doc);
  const toml::node* n = as_node(get(key));
  if (!n) return def;
  if (!n->is_boolean()) fail(key, "true or false");
  return n->value<bool>().value();
}

std::string Table::string(const char* key, const std::string& def, const char* doc,
                          const std::vector<std::string>& allowed) const {
  std::string expected = "a string";
  if (!allowed.empty()) {
    expected = "one of";
    for (const auto& a : allowed) expected += " \"" + a + "\"";
  }
  help(key, def.empty() ? std::string("default none") : "default \"" + def + "\"", allowed.empty() ? "" : expected,
       doc);
  const toml::node* n = as_node(get(key));
  if (!n) return def;
  if (!n->is_string()) fail(key, expected);
  std::string v = n->value<std::string>().value();
  if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), v) == allowed.end()) fail(key, expected);
  return v;
}

core::Vec3 Table::vec3(const char* key, std::optional<core::Vec3> def, const char* doc, Range r) const {
  auto text = [](const core::Vec3& v) {
    return "[" + format_number(v.x) + ", " + format_number(v.y) + ", " + format_number(v.z) + "]";
  };
  help(key, def ? "default " + text(*def) : std::string("required"), "", doc);
  const toml::node* n = as_node(get(key));
  if (!n) {
    if (!def && !describing()) fail(key, "an array of 3 numbers (the key is required)");
    return def.value_or(core::Vec3{});
  }
  const toml::array* a = n->as_array();
  const bool bounded = r.lo > -1e300 || r.hi < 1e300;
  const std::string expected = bounded ? "an array of 3 numbers in " + range_text(r) : "an array of 3 finite numbers";
  if (!a || a->size() != 3) fail(key, expected);
  core::Vec3 v;
  for (int c = 0; c < 3; ++c) {
    const toml::node& e = *a->get(c);
    if (!e.is_number()) fail(key, expected);
    v[c] = e.value<double>().value();
    if (!in_range(v[c], r)) fail(key, expected);
  }
  return v;
}

core::Index3 Table::index3(const char* key, std::optional<core::Index3> def, long long lo, long long hi,
                           const char* doc) const {
  const std::string expected = "an array of 3 integers in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  help(key,
       def ? "default [" + std::to_string((*def)[0]) + ", " + std::to_string((*def)[1]) + ", " +
                 std::to_string((*def)[2]) + "]"
           : std::string("required"),
       "integers in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]", doc);
  const toml::node* n = as_node(get(key));
  if (!n) {
    if (!def && !describing()) fail(key, expected + " (the key is required)");
    return def.value_or(core::Index3{0, 0, 0});
  }
  const toml::array* a = n->as_array();
  if (!a || a->size() != 3) fail(key, expected);
  core::Index3 v;
  for (int c = 0; c < 3; ++c) {
    const toml::node& e = *a->get(c);
    if (!e.is_integer()) fail(key, expected);
    const long long x = e.value<long long>().value();
    if (x < lo || x > hi) fail(key, expected);
    v[c] = static_cast<int>(x);
  }
  return v;
}

std::vector<std::string> Table::strings(const char* key, const char* doc, const std::vector<std::string>& allowed,
                                        const std::string& allowed_text) const {
  std::string names;
  for (const auto& a : allowed) names += (names.empty() ? "\"" : ", \"") + a + "\"";
  const std::string expected = allowed.empty()        ? "an array of strings"
                               : allowed_text.empty() ? "names among " + names
                                                      : allowed_text;
  help(key, "default []", allowed.empty() ? "" : "any of " + names, doc);
  const toml::node* n = as_node(get(key));
  std::vector<std::string> out;
  if (!n) return out;
  const toml::array* a = n->as_array();
  if (!a) fail(key, expected);
  for (const auto& el : *a) {
    const auto v = el.value<std::string>();
    if (!v || (!allowed.empty() && std::find(allowed.begin(), allowed.end(), *v) == allowed.end()))
      throw core::InputError(file() + ": key '" + path(key) + "': expected " + expected + ", got " + describe(el));
    out.push_back(*v);
  }
  return out;
}

std::optional<Table> Table::table(const char* key, const char* doc) const {
  if (describing()) {
    doc_->help_.push_back("  [" + path(key) + "]  " + doc);
    return Table(doc_, nullptr, path(key));
  }
  const toml::node* n = as_node(get(key));
  if (!n) return std::nullopt;
  if (!n->is_table()) fail(key, "a table");
  return Table(doc_, n->as_table(), path(key));
}

std::vector<Table> Table::tables(const char* key, const char* doc) const {
  std::vector<Table> out;
  if (describing()) {
    doc_->help_.push_back("  [[" + path(key) + "]]  " + doc);
    out.push_back(Table(doc_, nullptr, path(key)));
    return out;
  }
  const toml::node* n = as_node(get(key));
  if (!n) return out;
  const toml::array* a = n->as_array();
  if (!a || !a->is_array_of_tables()) fail(key, "an array of tables ([[" + path(key) + "]])");
  int e = 0;
  for (const auto& el : *a) out.push_back(Table(doc_, el.as_table(), path(key) + "[" + std::to_string(e++) + "]"));
  return out;
}

}  // namespace ghostflip::config
